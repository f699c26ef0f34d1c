"""Feature names of the stage datasets: the contract with the policy (DESIGN.md §6).

Text reaches the policy as token ids of the shipped tokenizer under ``observation.text.*``: LeRobot
only forwards ``observation.*``, ``action``, ``next.reward/done/truncated``, ``*_is_pad`` and a few
complementary keys (``task``, ``index``...) to ``policy.forward``, and a string under
``observation.*`` breaks collation once delta indices are set. The raw text stays readable in the
top-level ``text.*`` string columns (dropped before the policy, shown by ``dataset[i]``, the hub's
parquet viewer and the dataset card). See docs/datasets.md.
"""

from __future__ import annotations

from lerobot_muvla.constants import OBS_DEPTH, OBS_MAP, OBS_RGB, OBS_SEMANTIC, OBS_STATE, STAGE_NUMBERS
from lerobot_muvla.data.rewards import REWARD_TYPES

FPS = 10  # the simulator has no clock; 10 Hz like the objectnav EnvConfig, so delta_timestamps = k / 10

RGB, MAP, STATE, DEPTH, SEMANTIC = OBS_RGB, OBS_MAP, OBS_STATE, OBS_DEPTH, OBS_SEMANTIC
ACTION = "action"
TASK = "task"
DONE = "next.done"
REWARD = "next.reward"
DISTANCE = "distance_to_goal"  # privileged geodesic d_t: top level on purpose, never an observation

DESCRIPTION_IDS = "observation.text.description_ids"  # D_t token ids, right-padded with PAD_ID
COT_IDS = "observation.text.cot_ids"  # template CoT token ids (stage 1)
TEXT_ID_KEYS = (DESCRIPTION_IDS, COT_IDS)
DESCRIPTION_TEXT = "text.description"
COT_TEXT = "text.cot"
FACTS_TEXT = "text.facts"  # MapFacts as JSON: the ground truth the text was generated from

# Reward variants kept side by side in stage 3 (top level: visible, not forwarded); next.reward holds
# the one selected at build time.
REWARD_COLUMNS = {kind: f"reward.{kind}" for kind in REWARD_TYPES}
HISTORY_ONLY = "augment.history_only"  # stage 2, bool: a stop clip's frame kept only as history
RTG = "reward.rtg"  # reference RTG of next.reward (K and gamma in meta/info.json "muvla")

# Per-episode metadata: extra columns of LeRobot's own meta/episodes table (kept by aggregation).
EPISODE_COLUMNS = (
    "muvla/source",
    "muvla/agent",
    "muvla/success",
    "muvla/spl",
    "muvla/soft_spl",
    "muvla/house_seed",
    "muvla/goal",
    "muvla/episode_id",
    "muvla/trajectory_index",
    "muvla/start_distance",
    "muvla/final_distance",
    "muvla/num_steps",
    "muvla/called_stop",
    "muvla/truncated",
    "muvla/augmented",
    "muvla/source_episode",
)

STAGES = tuple(f"stage{n}" for n in STAGE_NUMBERS.values())  # the stage datasets' folders


def image_feature(size: int) -> dict:
    return {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]}


def scalar(dtype: str = "float32") -> dict:
    return {"dtype": dtype, "shape": (1,), "names": None}


def string_feature() -> dict:
    return {"dtype": "string", "shape": (1,), "names": None}


def ids_feature(length: int) -> dict:
    if length < 1:
        raise ValueError(f"token id length must be >= 1, got {length}")
    return {"dtype": "int64", "shape": (int(length),), "names": None}


def common_features(image_size: int, rgb_size: int) -> dict:
    return {
        RGB: image_feature(rgb_size),
        MAP: image_feature(image_size),
        STATE: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "yaw"]},
        ACTION: {"dtype": "float32", "shape": (1,), "names": ["action_id"]},
        DONE: scalar("bool"),
    }


def stage_features(
    stage: str,
    image_size: int,
    rgb_size: int,
    description_len: int,
    cot_len: int,
    with_description: bool = True,
    with_cot: bool = True,
) -> dict:
    """The LeRobot feature dict of one stage (see docs/datasets.md for what each key means)."""
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; expected one of {STAGES}")
    feats = common_features(image_size, rgb_size)
    if stage == "stage1":
        if not (with_description or with_cot):
            raise ValueError("stage1 needs a text target: --no-cot and --no-description cannot both be set")
        if with_description:
            feats[DESCRIPTION_IDS] = ids_feature(description_len)
            feats[DESCRIPTION_TEXT] = string_feature()
        if with_cot:
            feats[COT_IDS] = ids_feature(cot_len)
            feats[COT_TEXT] = string_feature()
        feats[FACTS_TEXT] = string_feature()
        return feats
    feats[DESCRIPTION_IDS] = ids_feature(description_len)
    feats[DESCRIPTION_TEXT] = string_feature()
    if stage == "stage2":
        feats[HISTORY_ONLY] = scalar("bool")
    if stage == "stage3":
        feats[REWARD] = scalar()
        feats[DISTANCE] = scalar()
        for col in REWARD_COLUMNS.values():
            feats[col] = scalar()
        feats[RTG] = scalar()
    return feats
