"""One call for the per-frame texts a dataset builder or the inference processor needs."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_muvla.mapping.cot import CoTGenerator, generate_cot
from lerobot_muvla.mapping.describe import MAX_ACTION_RUNS, describe, map_description
from lerobot_muvla.mapping.facts import MapFacts, mapper_facts


@dataclass(frozen=True)
class FrameText:
    facts: MapFacts  # the structured truth behind the texts
    map_info: str  # I_t
    description: str  # D_t = {I_t, a_0..a_t}
    cot: str  # template CoT unless another generator was given


def frame_text(
    mapper,
    env_id: int = 0,
    actions=(),
    goal: str | None = None,
    cot_generator: CoTGenerator | None = None,
    max_runs: int = MAX_ACTION_RUNS,
    view_radius: float | None = None,
) -> FrameText:
    """Facts, I_t, D_t and CoT of one environment of a SemanticMapper at its latest pose.

    ``actions`` are the action ids a_0..a_t taken so far in the episode; ``view_radius`` limits the
    objects to those the map image shows (facts.view_radius_m; the datasets use it).
    """
    facts = mapper_facts(mapper, env_id, goal, view_radius)
    d = map_description(facts, actions, max_runs)
    return FrameText(facts, describe(facts), d, generate_cot(facts, d, cot_generator))
