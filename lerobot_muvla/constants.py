"""Project-wide constants shared by the simulator, the mapper, the agents and the policy.

They follow Habitat ObjectNav (objectnav_hm3d) so that a Habitat backend can replace the embedded
simulator behind the same interfaces.
"""

# Semantic categories (C = 15), L3MVN's HM3D list, in this order. Category index c is stored as
# semantic id c + 1 in rendered semantic images (0 = no object: walls, floor, ceiling, nothing).
CATEGORIES: tuple[str, ...] = (
    "chair",
    "sofa",
    "plant",
    "bed",
    "toilet",
    "tv_monitor",
    "bathtub",
    "shower",
    "fireplace",
    "appliances",
    "towel",
    "sink",
    "chest_of_drawers",
    "table",
    "stairs",
)
NUM_CATEGORIES = len(CATEGORIES)
CATEGORY_INDEX = {name: i for i, name in enumerate(CATEGORIES)}

# HM3D ObjectNav's six goal categories.
GOAL_CATEGORIES: tuple[str, ...] = ("chair", "bed", "plant", "toilet", "tv_monitor", "sofa")

# Habitat action ids.
ACTION_STOP = 0
ACTION_MOVE_FORWARD = 1
ACTION_TURN_LEFT = 2
ACTION_TURN_RIGHT = 3
ACTION_NAMES: tuple[str, ...] = ("stop", "move_forward", "turn_left", "turn_right")
# One letter per action id, for the action strings of the evaluation rows (episodes.jsonl "actions").
ACTION_LETTERS = "SFLR"
NUM_ACTIONS = 4

# Agent and sensors (Habitat objectnav_hm3d).
AGENT_HEIGHT = 0.88
AGENT_RADIUS = 0.18
CAMERA_HEIGHT = 0.88
HFOV_DEG = 79.0
MIN_DEPTH = 0.5
MAX_DEPTH = 5.0
FORWARD_STEP = 0.25
TURN_ANGLE_DEG = 30.0
MAX_EPISODE_STEPS = 500
SUCCESS_DISTANCE = 0.1
VIEW_POINT_RADIUS = 1.0

# Grids: navigation and semantic map share the 5 cm cell.
CELL_SIZE = 0.05

# The observation keys a policy sees (LeRobot's names): the env's features_map maps its outputs to
# them, and the stage datasets store the images and the state under them.
OBS_RGB = "observation.images.rgb"
OBS_MAP = "observation.images.map"
OBS_STATE = "observation.state"
OBS_DEPTH = "observation.depth"
OBS_SEMANTIC = "observation.semantic"

# The paper's three training stages in order: stage N is STAGES[N - 1] (datasets: stage1..stage3).
STAGES: tuple[str, ...] = ("map_understanding", "behavior_cloning", "reward_amplification")
STAGE_NUMBERS: dict[str, int] = {name: i + 1 for i, name in enumerate(STAGES)}


def task_description(goal: str) -> str:
    """The instruction for a goal category, e.g. "Find a chair." (underscores become spaces)."""
    if goal not in CATEGORY_INDEX:
        raise ValueError(f"unknown goal category {goal!r}; expected one of {GOAL_CATEGORIES}")
    return f"Find a {goal.replace('_', ' ')}."


def goal_from_task(task: str) -> str:
    """The goal category of an instruction written by task_description ("Find a chair." -> "chair")."""
    text = task.strip()
    if text.startswith("Find a ") and text.endswith("."):
        goal = text[len("Find a ") : -1].replace(" ", "_")
        if goal in CATEGORY_INDEX:
            return goal
    raise ValueError(
        f"instruction {task!r} names no goal category: expected 'Find a <category>.' with one of "
        f"{GOAL_CATEGORIES}"
    )
