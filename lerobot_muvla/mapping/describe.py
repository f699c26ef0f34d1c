"""Map description I_t and D_t = {I_t, a_0..a_t} as text, rule-generated from MapFacts.

The grammar is closed (every literal lives in TEMPLATES or in the phrase tables below, and
vocabulary.py derives VOCABULARY from them), so the text fits a small word-level tokenizer and can be
parsed back: parse_object_facts(text) recovers the (category, direction, distance) triples.
"""

from __future__ import annotations

import re

from lerobot_muvla.constants import ACTION_NAMES, CATEGORIES, MAX_EPISODE_STEPS
from lerobot_muvla.mapping.facts import DIRECTIONS, DISTANCE_BUCKETS, MapFacts, SectorFact, TrajectoryFact

# Noun forms (singular with article, plural); "stairs" takes no article.
NOUNS: dict[str, tuple[str, str]] = {
    "chair": ("a chair", "chairs"),
    "sofa": ("a sofa", "sofas"),
    "plant": ("a plant", "plants"),
    "bed": ("a bed", "beds"),
    "toilet": ("a toilet", "toilets"),
    "tv_monitor": ("a tv monitor", "tv monitors"),
    "bathtub": ("a bathtub", "bathtubs"),
    "shower": ("a shower", "showers"),
    "fireplace": ("a fireplace", "fireplaces"),
    "appliances": ("an appliance", "appliances"),
    "towel": ("a towel", "towels"),
    "sink": ("a sink", "sinks"),
    "chest_of_drawers": ("a chest of drawers", "chests of drawers"),
    "table": ("a table", "tables"),
    "stairs": ("stairs", "stairs"),
}
ACTION_WORDS: dict[int, str] = {i: name.replace("_", " ") for i, name in enumerate(ACTION_NAMES)}
MAX_NUMBER = MAX_EPISODE_STEPS  # numbers 0..MAX_NUMBER are words; larger ones are clamped
RECENT_SEGMENTS = 4
MAX_ACTION_RUNS = 16

TEMPLATES: tuple[str, ...] = (
    "Objects: {}.",
    "Objects: none seen.",
    "{} {} {}",  # count-noun direction distance
    "; ",
    "Space: {}.",
    "{} blocked by an obstacle",
    "{} unexplored",
    "{} free for {}, then an obstacle",
    "{} free for {}, then unexplored",
    "{} free for {}",
    "Unexplored: {}.",
    "Unexplored: none nearby.",
    "mostly {}",
    "some {}",
    "Trajectory: just started.",
    "Trajectory: {} {}, travelled {}; recently {}. The start is {} {}.",
    "Trajectory: {} {}, travelled {}; recently {}. The start is here.",
    "step",
    "steps",
    "less than 1 m",
    "about {} m",
    "did not move",
    "moved forward a little",
    "moved forward about {} m",
    "turned slightly left",
    "turned slightly right",
    "turned left",
    "turned right",
    "turned around",
    "looked around",
    ", ",
    "Actions: none yet.",
    "Actions: {}.",
    "{} earlier actions, then {}",
    "{} earlier action, then {}",
    "{} ({})",
    "more than {}",
)


def number(n: int | float) -> str:
    """An integer as a vocabulary word, clamped to MAX_NUMBER."""
    n = int(round(n))
    return str(n) if n <= MAX_NUMBER else f"more than {MAX_NUMBER}"


def count_phrase(n: int, singular: str, plural: str) -> str:
    """ "1 step", "40 steps"."""
    return f"{number(n)} {singular if n == 1 else plural}"


def travelled_phrase(distance_m: float) -> str:
    return "less than 1 m" if distance_m < 0.5 else f"about {number(distance_m)} m"


def object_phrase(category: str, count: int) -> str:
    singular, plural = NOUNS[category]
    return singular if count == 1 else f"{number(count)} {plural}"


def objects_text(facts: MapFacts) -> str:
    if not facts.objects:
        return "Objects: none seen."
    parts = [f"{object_phrase(o.category, o.count)} {o.direction} {o.distance}" for o in facts.objects]
    return f"Objects: {'; '.join(parts)}."


def sector_text(s: SectorFact) -> str:
    if s.free_m < 0.5:
        return (
            f"{s.direction} blocked by an obstacle" if s.ends == "obstacle" else f"{s.direction} unexplored"
        )
    if s.ends == "obstacle":
        return f"{s.direction} free for {s.free}, then an obstacle"
    if s.ends == "unexplored":
        return f"{s.direction} free for {s.free}, then unexplored"
    return f"{s.direction} free for {s.free}"


def space_text(facts: MapFacts) -> str:
    return f"Space: {'; '.join(sector_text(s) for s in facts.sectors)}."


def unexplored_text(facts: MapFacts) -> str:
    parts = []
    for level in ("mostly", "some"):
        dirs = [s.direction for s in facts.sectors if s.unexplored == level]
        if dirs:
            parts.append(f"{level} {', '.join(dirs)}")
    return f"Unexplored: {'; '.join(parts)}." if parts else "Unexplored: none nearby."


def segment_text(kind: str, amount: float) -> str | None:
    """One run of the trajectory as a phrase, None when it is too small to mention."""
    if kind == "forward":
        return "moved forward a little" if amount < 0.75 else f"moved forward about {number(amount)} m"
    a = abs(amount)
    side = "left" if amount > 0 else "right"
    if a < 15:
        return None
    if a < 60:
        return f"turned slightly {side}"
    if a < 135:
        return f"turned {side}"
    if a < 315:
        return "turned around"
    return "looked around"


def recent_moves(t: TrajectoryFact, n: int = RECENT_SEGMENTS) -> str:
    """The last n mentionable runs of the trajectory (read from its end: a frame's text costs the
    recent runs, not the whole episode)."""
    if n <= 0:  # phrases[-n:] with n <= 0 keeps other runs than the last n: the plain list
        phrases = [p for p in (segment_text(k, v) for k, v in t.segments) if p is not None]
        return ", ".join(phrases[-n:]) if phrases else "did not move"
    phrases = []
    for k, v in reversed(t.segments):
        p = segment_text(k, v)
        if p is not None:
            phrases.append(p)
            if len(phrases) == n:
                break
    return ", ".join(reversed(phrases)) if phrases else "did not move"


def trajectory_text(facts: MapFacts) -> str:
    t = facts.trajectory
    if t.steps == 0:
        return "Trajectory: just started."
    steps = count_phrase(t.steps, "step", "steps")
    head = f"Trajectory: {steps}, travelled {travelled_phrase(t.distance_m)}; recently {recent_moves(t)}."
    if t.start_distance_m < 0.5:
        return f"{head} The start is here."
    bucket = next(p for bound, p in DISTANCE_BUCKETS if t.start_distance_m < bound)
    return f"{head} The start is {bucket} {t.start_direction}."


def describe(facts: MapFacts) -> str:
    """I_t: objects by direction and distance, free/blocked/unexplored space, trajectory so far."""
    return " ".join((objects_text(facts), space_text(facts), unexplored_text(facts), trajectory_text(facts)))


_ACTION_IDS = frozenset(ACTION_WORDS)


def action_runs(actions) -> list[tuple[int, int]]:
    """Run-length encoding of an action id sequence: [(action, count), ...]."""
    runs: list[list[int]] = []
    for a in actions:
        a = int(a)
        if a not in ACTION_WORDS:
            raise ValueError(f"unknown action id {a}; expected one of {sorted(ACTION_WORDS)}")
        if runs and runs[-1][0] == a:
            runs[-1][1] += 1
        else:
            runs.append([a, 1])
    return [(a, n) for a, n in runs]


def actions_text(actions, max_runs: int = MAX_ACTION_RUNS) -> str:
    """The action history a_0..a_t, run-length summarised: "move forward (4), turn left (2)"."""
    seq = list(actions)
    try:
        ids = list(map(int, seq))
    except (TypeError, ValueError):
        action_runs(seq)  # the error it meets first (an unknown id before the unconvertible item)
        raise
    if not ids:
        return "Actions: none yet."
    if max_runs <= 0 or not _ACTION_IDS.issuperset(ids):
        runs = action_runs(ids)  # raises on an unknown id, as it names the first one
        shown = runs[-max_runs:]
        earlier = sum(n for _, n in runs[: len(runs) - len(shown)])
    else:
        # The last max_runs runs, read from the end (the same runs action_runs would end with).
        shown = []
        i = len(ids)
        while i > 0 and len(shown) < max_runs:
            a, j = ids[i - 1], i - 1
            while j > 0 and ids[j - 1] == a:
                j -= 1
            shown.append((a, i - j))
            i = j
        shown.reverse()
        earlier = i  # the actions before the shown runs
    body = ", ".join(f"{ACTION_WORDS[a]} ({number(n)})" for a, n in shown)
    if earlier:
        body = f"{count_phrase(earlier, 'earlier action', 'earlier actions')}, then {body}"
    return f"Actions: {body}."


def map_description(facts: MapFacts, actions=(), max_runs: int = MAX_ACTION_RUNS) -> str:
    """D_t = {I_t, a_0..a_t} as one text."""
    return f"{describe(facts)} {actions_text(actions, max_runs)}"


# --------------------------------------------------------------------------- parsing
_DIR_RE = "|".join(sorted((re.escape(d) for d in DIRECTIONS), key=len, reverse=True))
_BUCKET_RE = "|".join(re.escape(p) for _, p in DISTANCE_BUCKETS)
_NOUN_TO_CAT = {}
for _cat, (_sing, _plur) in NOUNS.items():
    _NOUN_TO_CAT[_sing] = _cat
    _NOUN_TO_CAT[_plur] = _cat
_NOUN_RE = "|".join(sorted((re.escape(n) for n in _NOUN_TO_CAT), key=len, reverse=True))
_OBJECT_RE = re.compile(rf"^(?:(\d+) )?({_NOUN_RE}) ({_DIR_RE}) ({_BUCKET_RE})$")


def parse_object_facts(text: str) -> list[tuple[str, str, str, int]]:
    """(category, direction, distance bucket, count) for each object stated in a description.

    Reads the "Objects: ...;" sentence of I_t (or of a model's imitation of it); unparseable items
    are skipped, so a checker can compare what was said with MapFacts.object_keys().
    """
    m = re.search(r"Objects: (.*?)\.(?: |$)", text)
    if not m or m.group(1) == "none seen":
        return []
    out = []
    for item in m.group(1).split("; "):
        mm = _OBJECT_RE.match(item.strip())
        if mm:
            count = int(mm.group(1)) if mm.group(1) else 1
            out.append((_NOUN_TO_CAT[mm.group(2)], mm.group(3), mm.group(4), count))
    return out


def _assert_nouns_cover_categories() -> None:
    missing = set(CATEGORIES) - set(NOUNS)
    if missing:
        raise RuntimeError(f"NOUNS lacks {missing}")


_assert_nouns_cover_categories()
