"""Demonstrators: a base agent (oracle, fbe, l3mvn, random) with optional noise, and the mix spec.

A source is written ``agent[+noise[+noise...]]``; noises are
  eps:P      with probability P a non-STOP action is replaced by a random move or turn,
  premature  STOP once the geodesic distance falls below r ~ U(1, 3) m (or after a random step
             budget ~ U(40, 300)), i.e. before reaching the goal,
  missed     the agent's first STOP and those of the next k ~ U(5, 25) steps are replaced by random
             moves or turns (it overshoots, may come back, may never stop),
  trunc[:F]  the episode is cut after F x (shortest-path steps + 12) steps, F ~ U(0.3, 0.9) unless
             given: a partial episode that never calls STOP.
A mix is ``source=weight,source=weight,...`` (weights are normalised).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_muvla.constants import ACTION_STOP, FORWARD_STEP

BASE_AGENTS = ("oracle", "fbe", "l3mvn", "random")
NOISE_KINDS = ("eps", "premature", "missed", "trunc")
# Paper: oracle shortest paths, frontier and language-prior exploration, and noisy/failed variants.
DEFAULT_MIX = (
    "oracle=0.2,fbe=0.2,l3mvn=0.2,"
    "oracle+eps:0.2=0.1,fbe+eps:0.1=0.05,l3mvn+eps:0.1=0.05,"
    "oracle+premature=0.05,oracle+missed=0.05,fbe+trunc=0.05,l3mvn+missed=0.05"
)


@dataclass(frozen=True)
class Noise:
    kind: str
    param: float | None = None

    def __str__(self) -> str:
        return self.kind if self.param is None else f"{self.kind}:{self.param:g}"


@dataclass(frozen=True)
class Source:
    agent: str
    noises: tuple[Noise, ...] = ()

    @property
    def name(self) -> str:
        return "+".join([self.agent, *(str(n) for n in self.noises)])


def parse_source(text: str) -> Source:
    """'oracle+eps:0.2' -> Source('oracle', (Noise('eps', 0.2),)), with errors naming the bad part."""
    parts = [p.strip() for p in text.strip().split("+")]
    agent = parts[0]
    if agent not in BASE_AGENTS:
        raise ValueError(f"source {text!r}: unknown agent {agent!r}; expected one of {BASE_AGENTS}")
    noises = []
    for part in parts[1:]:
        kind, _, value = part.partition(":")
        if kind not in NOISE_KINDS:
            raise ValueError(f"source {text!r}: unknown noise {kind!r}; expected one of {NOISE_KINDS}")
        param = None
        if value:
            try:
                param = float(value)
            except ValueError:
                raise ValueError(f"source {text!r}: noise parameter {value!r} is not a number") from None
        if kind == "eps" and not (param is not None and 0.0 < param <= 1.0):
            raise ValueError(f"source {text!r}: eps needs a probability in (0, 1], e.g. eps:0.2")
        if kind == "trunc" and param is not None and not 0.0 < param <= 1.0:
            raise ValueError(f"source {text!r}: trunc:F needs F in (0, 1]")
        if kind in ("premature", "missed") and param is not None:
            raise ValueError(f"source {text!r}: {kind} takes no parameter")
        noises.append(Noise(kind, param))
    if len({n.kind for n in noises}) != len(noises):
        raise ValueError(f"source {text!r}: a noise kind appears twice")
    return Source(agent, tuple(noises))


def parse_mix(text: str) -> list[tuple[Source, float]]:
    """'oracle=0.5,fbe+eps:0.1=0.5' -> [(Source, weight), ...] with weights summing to 1."""
    items = []
    for chunk in (c.strip() for c in text.split(",")):
        if not chunk:
            continue
        name, sep, weight = chunk.rpartition("=")
        if not sep:
            raise ValueError(f"mix item {chunk!r} needs a weight: SOURCE=WEIGHT (e.g. oracle=0.5)")
        try:
            w = float(weight)
        except ValueError:
            raise ValueError(f"mix item {chunk!r}: weight {weight!r} is not a number") from None
        if not (w > 0 and math.isfinite(w)):
            raise ValueError(f"mix item {chunk!r}: weight must be positive, got {w}")
        items.append((parse_source(name), w))
    if not items:
        raise ValueError(f"empty mix {text!r}")
    names = [s.name for s, _ in items]
    if len(set(names)) != len(names):
        raise ValueError(f"mix {text!r} lists a source twice")
    total = sum(w for _, w in items)
    return [(s, w / total) for s, w in items]


class NoisyAgent:
    """Wraps a base agent: the base always sees every observation (its own map stays current) and
    is told the action actually executed, then noise may change what is executed."""

    def __init__(self, base, noises: tuple[Noise, ...]):
        self.base = base
        self.noises = {n.kind: n for n in noises}
        self.name = "+".join([base.name, *(str(n) for n in noises)])
        self.budget: int | None = None

    def reset(self, sim, rng: np.random.Generator) -> None:
        self.base.reset(sim)
        self.sim, self.rng = sim, rng
        self.steps = 0
        self.events = {"random_actions": 0, "suppressed_stops": 0, "premature_stop": 0}
        n = self.noises
        self.stop_radius = float(rng.uniform(1.0, 3.0)) if "premature" in n else None
        self.stop_step = int(rng.integers(40, 301)) if "premature" in n else None
        self.miss_window = int(rng.integers(5, 26)) if "missed" in n else None
        self.miss_left: int | None = None
        self.budget = None
        if "trunc" in n:
            frac = n["trunc"].param if n["trunc"].param is not None else float(rng.uniform(0.3, 0.9))
            reference = sim.start_distance / FORWARD_STEP + 12
            self.budget = max(4, int(round(frac * reference)))

    def _random_move(self) -> int:
        return int(self.rng.integers(1, 4))

    def act(self, observation: dict) -> int:
        action = int(self.base.act(observation))
        n = self.noises
        if "missed" in n:
            if action == ACTION_STOP and self.miss_left is None:
                self.miss_left = self.miss_window
            if self.miss_left is not None and self.miss_left > 0:
                self.miss_left -= 1
                if action == ACTION_STOP:
                    action = self._random_move()
                    self.events["suppressed_stops"] += 1
        if "premature" in n and action != ACTION_STOP and not self.events["premature_stop"]:
            if self.sim.distance_to_goal <= self.stop_radius or self.steps >= self.stop_step:
                action = ACTION_STOP
                self.events["premature_stop"] = 1
        if "eps" in n and action != ACTION_STOP and self.rng.random() < n["eps"].param:
            action = self._random_move()
            self.events["random_actions"] += 1
        # The explorers detect collisions from "I moved forward but the GPS did not change": they
        # must know what was executed, or a replaced forward move reads as a wall.
        if hasattr(self.base, "last_action"):
            self.base.last_action = action
        self.steps += 1
        return action
