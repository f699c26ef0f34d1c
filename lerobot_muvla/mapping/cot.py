"""Chain-of-thought text for stage 1 (map understanding).

The paper had an external LLM write a CoT from D_t: past trajectory, current scene, a conclusion.
No LLM runs here, so TemplateCoT writes the same three parts from MapFacts, deterministically, and
starts with "[template]" so that template reasoning is never mistaken for LLM reasoning. To use an
LLM instead, pass any callable ``(facts, description) -> str`` (the CoTGenerator protocol), e.g.
``PromptedCoT(complete)`` around a completion function; see docs/mapping.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from lerobot_muvla.mapping.describe import NOUNS, count_phrase, object_phrase, recent_moves, travelled_phrase
from lerobot_muvla.mapping.facts import DIRECTIONS, MapFacts, ObjectFact

TEMPLATE_LABEL = "[template]"
# Which objects a goal tends to be found near (room co-occurrence, as language priors suggest).
RELATED: dict[str, tuple[str, ...]] = {
    "chair": ("table",),
    "bed": ("chest_of_drawers",),
    "plant": ("sofa", "fireplace"),
    "toilet": ("sink", "bathtub", "shower", "towel"),
    "tv_monitor": ("sofa", "fireplace"),
    "sofa": ("tv_monitor", "fireplace", "plant"),
}
# How to head towards something in a direction.
HEADING_PHRASES: dict[str, str] = {
    "ahead": "move forward",
    "ahead-left": "turn slightly left and move forward",
    "left": "turn left and move forward",
    "behind-left": "turn around to the left and move forward",
    "behind": "turn around and move forward",
    "behind-right": "turn around to the right and move forward",
    "right": "turn right and move forward",
    "ahead-right": "turn slightly right and move forward",
}
# Preference among equally promising directions: smaller turns first.
TURN_ORDER = ("ahead", "ahead-left", "ahead-right", "left", "right", "behind-left", "behind-right", "behind")
STOP_DISTANCE_M = 0.9  # goal cells this close count as reached (view points lie within 1 m)
MAX_SCENE_OBJECTS = 3

TEMPLATES: tuple[str, ...] = (
    "[template] Trajectory: {}. Scene: {}. Conclusion: {}.",
    "I have just started",
    "I have taken {} and travelled {}; recently I {}",
    "I see {}",
    "I see no objects yet",
    "{} {} {}",
    ", ",
    "; ahead is free for {}, then an obstacle",
    "; ahead is free for {}, then unexplored",
    "; ahead is free for {}",
    "; ahead is blocked",
    "; unexplored space lies mostly {}",
    "; unexplored space lies {}",
    " and ",
    "the {} is {} {} and close enough, so I should stop",
    "the {} is {} {}, so I should {} to reach it",
    "no {} is seen yet, but {} is {} {} and {} are often near {}, so I should explore {}",
    "no {} is seen yet; {} is the most promising direction, because free space there leads into unexplored area, so I should {}",
    "no {} is seen yet; the area {} is still unexplored, so I should {}",
    "no {} is seen and the area around me is explored, so I should {} to reach a new area",
    "{} is the most promising direction, because free space there leads into unexplored area, so I should {}",
    "the area {} is still unexplored, so I should {}",
    "the area around me is explored, so I should {} to reach a new area",
)


@runtime_checkable
class CoTGenerator(Protocol):
    """Anything that writes a CoT from the structured facts and the D_t text."""

    def __call__(self, facts: MapFacts, description: str) -> str: ...


def _goal_name(goal: str) -> str:
    """The goal's singular noun without article ("chair", "tv monitor", "appliance")."""
    singular = NOUNS[goal][0]
    return singular.split(" ", 1)[1] if singular.startswith(("a ", "an ")) else singular


def _trajectory_part(facts: MapFacts) -> str:
    t = facts.trajectory
    if t.steps == 0:
        return "I have just started"
    steps = count_phrase(t.steps, "step", "steps")
    return (
        f"I have taken {steps} and travelled {travelled_phrase(t.distance_m)}; recently I {recent_moves(t)}"
    )


def _scene_part(facts: MapFacts) -> str:
    goal_objs = list(facts.goal_objects)
    others = [o for o in facts.objects if o.category != facts.goal]
    shown = (goal_objs + others)[:MAX_SCENE_OBJECTS]
    if shown:
        scene = "I see " + ", ".join(
            f"{object_phrase(o.category, o.count)} {o.direction} {o.distance}" for o in shown
        )
    else:
        scene = "I see no objects yet"
    ahead = facts.sector("ahead")
    if ahead.free_m < 0.5:
        scene += "; ahead is blocked"
    elif ahead.ends == "obstacle":
        scene += f"; ahead is free for {ahead.free}, then an obstacle"
    elif ahead.ends == "unexplored":
        scene += f"; ahead is free for {ahead.free}, then unexplored"
    else:
        scene += f"; ahead is free for {ahead.free}"
    mostly = [s.direction for s in facts.sectors if s.unexplored == "mostly"]
    some = [s.direction for s in facts.sectors if s.unexplored == "some"]
    if mostly:
        scene += f"; unexplored space lies mostly {_join(mostly)}"
    elif some:
        scene += f"; unexplored space lies {_join(some)}"
    return scene


def _join(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def promising_direction(facts: MapFacts) -> tuple[str, str] | None:
    """(direction, reason) for exploration: free space into unexplored area, else unexplored area."""
    by_dir = {s.direction: s for s in facts.sectors}
    frontier = [d for d in TURN_ORDER if by_dir[d].ends == "unexplored" and by_dir[d].free_m >= 0.5]
    if frontier:
        best = max(frontier, key=lambda d: (by_dir[d].unexplored_fraction, -TURN_ORDER.index(d)))
        return best, "frontier"
    unknown = [d for d in TURN_ORDER if by_dir[d].unexplored != "none"]
    if unknown:
        return max(unknown, key=lambda d: (by_dir[d].unexplored_fraction, -TURN_ORDER.index(d))), "unexplored"
    return None


def _related_object(facts: MapFacts) -> ObjectFact | None:
    related = RELATED.get(facts.goal or "", ())
    candidates = [o for o in facts.objects if o.category in related]
    return min(candidates, key=lambda o: o.distance_m) if candidates else None


def _conclusion_part(facts: MapFacts) -> str:
    goal = facts.goal
    if goal is not None and facts.goal_objects:
        o = facts.goal_objects[0]
        if o.distance_m < STOP_DISTANCE_M:
            return f"the {_goal_name(goal)} is {o.direction} {o.distance} and close enough, so I should stop"
        return f"the {_goal_name(goal)} is {o.direction} {o.distance}, so I should {HEADING_PHRASES[o.direction]} to reach it"
    if goal is not None:
        rel = _related_object(facts)
        if rel is not None:
            return (
                f"no {_goal_name(goal)} is seen yet, but {object_phrase(rel.category, 1)} is {rel.direction} "
                f"{rel.distance} and {NOUNS[goal][1]} are often near {NOUNS[rel.category][1]}, so I should explore {rel.direction}"
            )
    choice = promising_direction(facts)
    prefix = f"no {_goal_name(goal)} is seen yet; " if goal is not None else ""
    if choice is not None and choice[1] == "frontier":
        d = choice[0]
        return (
            f"{prefix}{d} is the most promising direction, because free space there leads into unexplored area, "
            f"so I should {HEADING_PHRASES[d]}"
        )
    if choice is not None:
        return f"{prefix}the area {choice[0]} is still unexplored, so I should {HEADING_PHRASES[choice[0]]}"
    longest = max(DIRECTIONS, key=lambda d: (facts.sector(d).free_m, -TURN_ORDER.index(d)))
    lead = f"no {_goal_name(goal)} is seen and " if goal is not None else ""
    return f"{lead}the area around me is explored, so I should {HEADING_PHRASES[longest]} to reach a new area"


class TemplateCoT:
    """Deterministic template CoT: "[template] Trajectory: ... Scene: ... Conclusion: ..."."""

    def __call__(self, facts: MapFacts, description: str = "") -> str:
        return (
            f"{TEMPLATE_LABEL} Trajectory: {_trajectory_part(facts)}. Scene: {_scene_part(facts)}. "
            f"Conclusion: {_conclusion_part(facts)}."
        )


DEFAULT_PROMPT = (
    "You are a navigation agent reading a top-down semantic map. Map description and action history:\n"
    "{description}\n"
    "Goal: {goal}.\n"
    "Think step by step in three parts: your past trajectory, the current scene, and a conclusion on "
    "where to go next and why."
)


class PromptedCoT:
    """CoT from an external LLM: builds a prompt from D_t and calls ``complete(prompt) -> str``.

    ``complete`` is any completion function (an HF pipeline, an API client); nothing is called at
    import time and no network is used unless the supplied function does so.
    """

    def __init__(self, complete: Callable[[str], str], prompt: str = DEFAULT_PROMPT):
        self.complete = complete
        self.prompt = prompt

    def __call__(self, facts: MapFacts, description: str) -> str:
        goal = _goal_name(facts.goal) if facts.goal else "explore the house"
        return self.complete(self.prompt.format(description=description, goal=goal)).strip()


def generate_cot(facts: MapFacts, description: str, generator: CoTGenerator | None = None) -> str:
    """The CoT for one frame, by ``generator`` (default: TemplateCoT)."""
    return (generator or TemplateCoT())(facts, description)
