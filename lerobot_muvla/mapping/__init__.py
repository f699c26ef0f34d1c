"""Semantic map for MUVLA (paper: "Semantic Map Construction", "Stage 1: Map Understanding").

- SemanticMapper (mapper.py): batched SemExp-style K x M x M map from depth + semantics + pose.
- EgoMapRenderer (egomap.py): the heading-up egocentric map image the model sees.
- extract_facts / describe / map_description (facts.py, describe.py): I_t and D_t as text.
- TemplateCoT / CoTGenerator (cot.py): chain-of-thought text, template or external LLM.
- frame_text (text.py): facts, I_t, D_t and CoT of a mapper's environment in one call.
- VOCABULARY / tokenize (vocabulary.py): the closed vocabulary of all generated text.
- evaluate_episode (accuracy.py) and run_mapping_benchmark (bench.py): accuracy and speed.

Orientation and channels: grid.py. Importing this package is light (numpy, numba, cv2).
"""

from lerobot_muvla.mapping.cot import CoTGenerator, PromptedCoT, TemplateCoT, generate_cot
from lerobot_muvla.mapping.describe import actions_text, describe, map_description, parse_object_facts
from lerobot_muvla.mapping.egomap import EgoMapRenderer
from lerobot_muvla.mapping.facts import (
    DIRECTIONS,
    DISTANCE_BUCKETS,
    MapFacts,
    ObjectFact,
    SectorFact,
    TrajectoryFact,
    extract_facts,
    mapper_facts,
)
from lerobot_muvla.mapping.grid import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    CHANNEL_NAMES,
    NUM_CHANNELS,
    cell_to_pose,
    episode_to_world,
    pose_to_cell,
    world_to_episode,
)
from lerobot_muvla.mapping.mapper import SemanticMapper
from lerobot_muvla.mapping.noise import SemanticNoise
from lerobot_muvla.mapping.palette import PALETTE, PALETTE_NAMES, legend_image
from lerobot_muvla.mapping.text import FrameText, frame_text
from lerobot_muvla.mapping.vocabulary import VOCABULARY, out_of_vocabulary, tokenize

__all__ = [
    "CH_CATEGORY0",
    "CH_EXPLORED",
    "CH_OBSTACLE",
    "CHANNEL_NAMES",
    "DIRECTIONS",
    "DISTANCE_BUCKETS",
    "NUM_CHANNELS",
    "PALETTE",
    "PALETTE_NAMES",
    "VOCABULARY",
    "CoTGenerator",
    "EgoMapRenderer",
    "FrameText",
    "MapFacts",
    "ObjectFact",
    "PromptedCoT",
    "SectorFact",
    "SemanticMapper",
    "SemanticNoise",
    "TemplateCoT",
    "TrajectoryFact",
    "actions_text",
    "cell_to_pose",
    "describe",
    "episode_to_world",
    "extract_facts",
    "frame_text",
    "generate_cot",
    "legend_image",
    "map_description",
    "mapper_facts",
    "out_of_vocabulary",
    "parse_object_facts",
    "pose_to_cell",
    "tokenize",
    "world_to_episode",
]
