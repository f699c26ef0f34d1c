"""Sharing stage datasets and MUVLA checkpoints through a Hugging Face-style hub.

Nothing here touches the network at import time; the hub is the one huggingface_hub is pointed at
(HF_ENDPOINT, or ``endpoint=``). Modules: ``errors`` (one clear exception for every failed push),
``upload`` (create the repo and commit files in one commit), ``dataset`` (push a stage dataset with
its card and LeRobot's v3.0 tag), ``checkpoint`` (push a lerobot-train checkpoint),
``model_card`` and ``metrics`` (the checkpoint's card: stage, data, measured metrics).
"""

from lerobot_muvla.hub.errors import HubPushError

__all__ = ["HubPushError"]
