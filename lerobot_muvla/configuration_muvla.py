"""MUVLAConfig: the LeRobot policy config of MUVLA (``--policy.type=muvla``).

The module name is load-bearing: LeRobot's factory derives ``modeling_muvla.MUVLAPolicy`` and
``processor_muvla.make_muvla_pre_post_processors`` from it. The network's sizes are inherited from
``lerobot_muvla.model.settings.NetworkSettings`` (see docs/model.md), the one place they are
defined; the defaults are the small CPU model.
"""

from __future__ import annotations

import math
import sys
import weakref
from dataclasses import dataclass, field

from draccus.parsers.decoding import decode_dataclass
from draccus.utils import DecodingError
from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature, PreTrainedConfig
from lerobot.optim import AdamWConfig, CosineDecayWithWarmupSchedulerConfig

from lerobot_muvla.constants import STAGES
from lerobot_muvla.data import features as F
from lerobot_muvla.data.map_config import MapConfig
from lerobot_muvla.data.rewards import REWARD_TYPES
from lerobot_muvla.model.settings import MAP_ENCODERS, NetworkSettings

REWARD_WEIGHTINGS = ("softplus", "none", "exp")
STAGE3_OBJECTIVES = ("reward_amplification", "grpo")

# The dataset features the policy reads (one home: data/features.py).
RGB_KEY, MAP_KEY, STATE_KEY, DEPTH_KEY, SEMANTIC_KEY = F.RGB, F.MAP, F.STATE, F.DEPTH, F.SEMANTIC
DESCRIPTION_IDS_KEY, COT_IDS_KEY, REWARD_KEY = F.DESCRIPTION_IDS, F.COT_IDS, F.REWARD
# Stage 2: True on a stop clip's first frames, which are there only as the history of the next ones
# (their own samples have padded history, like an episode start): no action loss on them.
HISTORY_ONLY_KEY = F.HISTORY_ONLY


class MUVLAConfigError(DecodingError):
    """A bad config value while draccus decodes the config (lerobot-train / lerobot-eval's command
    line, a checkpoint's config.json). draccus replaces a ValueError raised by ``__post_init__`` by
    "Couldn't instantiate class MUVLAConfig using the given arguments." and LeRobot prints only that;
    a DecodingError passes through with its message. Built anywhere else, the config raises ValueError."""

    def __init__(self, message: str):
        super().__init__((), message)

    def __reduce__(self):
        return type(self), (self.message,)


def _decoded_by_draccus() -> bool:
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code is decode_dataclass.__code__:
            return True
        frame = frame.f_back
    return False


def _listed(values: tuple[str, ...]) -> str:
    return ", ".join(values)


_MAP = MapConfig()  # the map settings' defaults (one home: data/map_config.py)

# The datasets (LeRobotDatasetMetadata) already checked by _check_dataset_being_loaded, with the
# config settings they were checked for.
_CHECKED_DATASETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _map_fields() -> dict[str, str]:
    """{MapConfig field: MUVLAConfig field}: the policy names each map setting with a map_ prefix
    (map_size keeps its name)."""
    import dataclasses

    return {
        f.name: f.name if f.name.startswith("map_") else f"map_{f.name}"
        for f in dataclasses.fields(MapConfig)
    }


@PreTrainedConfig.register_subclass("muvla")
@dataclass
class MUVLAConfig(PreTrainedConfig, NetworkSettings):
    """Every field of the MUVLA policy. The network's sizes and switches (image sizes, n_history,
    chunk_size, E_obs, E_map, G_H, F, the LLM, the heads' widths) are inherited from
    ``lerobot_muvla.model.settings.NetworkSettings``, their one definition; the fields below are the
    policy's own."""

    # ---- training stage (paper §Training): which loss forward() computes and what is frozen.
    # "map_understanding" (stage 1: D_t / CoT text from the map), "behavior_cloning" (stage 2: CE on
    # the next chunk_size actions + auxiliary D_t text), "reward_amplification" (stage 3: reward-
    # weighted BC + expectile RTG regression). Continue a checkpoint with --policy.path=... --policy.stage=...
    stage: str = "behavior_cloning"

    # ---- time structure (n_history and chunk_size: NetworkSettings)
    n_obs_steps: int = 1  # LeRobot's field; MUVLA's history is n_history, not stacked obs steps
    n_action_steps: int = (
        4  # actions executed from each predicted chunk before deciding again (<= chunk_size)
    )
    # Action choice at inference. 0: greedy (argmax), deterministic. > 0: move/turn actions drawn
    # from softmax(logits / T) (torch's RNG: lerobot-eval's --seed), so a policy pressed against a
    # wall, seeing the same frame again, does not repeat the same blocked action forever; STOP ends
    # an episode for good and is taken only where it is the most likely action.
    action_temperature: float = 0.0
    # STOP is taken only where it is the most likely action and its probability is at least this
    # (0: wherever it is the most likely). A policy that stops early, away from the goal, can be made
    # to stop only when sure; the best (or drawn) move is taken instead.
    stop_threshold: float = 0.0

    # ---- instruction
    instruction_max_length: int = 16  # task strings are tokenised to this many ids ("Find a chair." = 4)

    # ---- stage-2 auxiliary text loss: D_t (observation.text.description_ids) predicted from the
    # fused tokens, "to enhance data diversity and prevent overfitting" (paper). It costs 3-5x a BC
    # step per sample, so it is applied to the first ceil(fraction * B) samples of each batch.
    text_loss_weight: float = 0.1
    text_loss_fraction: float = 0.125

    # ---- stage-1 targets (ablations "CoT off" / "description off")
    use_description: bool = True
    use_cot: bool = True

    # ---- stage 3 (reward amplification): L = w(RTG_t) * L_BC + rtg_lambda * L_expectile(tau)
    use_reward_head: bool = True  # ablation "reward head off" (stage 3 then is plain BC)
    rtg_tau: float = 0.3  # expectile; < 0.5 is an upper expectile with the paper's sign (docs/model.md)
    rtg_horizon: int = 4  # K: RTG_t = sum_{k<K} gamma^k R_{t+k}; also the stage-3 reward window
    rtg_gamma: float = 0.9
    rtg_lambda: float = 0.5
    reward_weighting: str = "softplus"  # softplus (paper) / none / exp (ablations)
    # What the stage-3 dataset's next.reward holds: progress4 / instant / turning (checked against
    # the dataset's meta/muvla.json; "instant" uses RTG_t = R_t, one step).
    reward_type: str = "progress4"
    # What stage 3 optimises: "reward_amplification" (the paper's method, above) or "grpo", Table 4's
    # last row: per training sample a group of grpo_group_size chunks drawn from the policy, each
    # rewarded 0.25 per action equal to the dataset's, advantages normalised within the group, the
    # clipped GRPO objective with a KL term (grpo_kl_weight) to the stage-2 policy; offline.
    stage3_objective: str = "reward_amplification"
    grpo_group_size: int = 4
    grpo_clip: float = 0.2
    grpo_kl_weight: float = 0.04
    grpo_temperature: float = 1.0

    # ---- training speed: outputs of the frozen encoders (E_obs always, E_map in stages 2-3) per
    # dataset frame (the batch's "index"), reused when a frame comes back; least recently used out
    # beyond this many MiB (about 64 KiB per frame by default). 0 switches the caches off.
    feature_cache_mb: int = 2048

    # ---- online map (inference processor). Overwritten from the training dataset's meta/muvla.json
    # "map" when a policy is built for a dataset, so lerobot-eval maps exactly as the data were built.
    map_size: int = _MAP.map_size
    map_crop_m: float = _MAP.crop_m
    map_crop_max_m: float = _MAP.crop_max_m  # > map_crop_m: the enlarging crop (MapConfig)
    map_sensor_width: int = _MAP.sensor_width
    map_sensor_height: int = _MAP.sensor_height
    map_hfov_deg: float = _MAP.hfov_deg
    map_camera_height: float = _MAP.camera_height
    map_min_depth: float = _MAP.min_depth
    map_max_depth: float = _MAP.max_depth
    map_mark_goal: bool = _MAP.mark_goal
    map_horizon_px: int = _MAP.horizon_px  # > 0: the map image's horizon ring (MapConfig)

    # ---- normalisation: images IDENTITY (the network normalises inside), state only feeds the
    # mapper (raw pose needed; MEAN_STD allowed, the map step runs before the normaliser), ACTION
    # IDENTITY (discrete Habitat ids stored as float).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # ---- optimizer / scheduler presets (AdamW, cosine with warm-up)
    optimizer_lr: float = 3e-4
    optimizer_betas: tuple[float, float] = (0.9, 0.95)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 0.01
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 200
    scheduler_decay_steps: int = 20_000
    scheduler_decay_lr: float = 3e-5

    def __post_init__(self):
        super().__post_init__()
        try:
            self._check_values()
        except ValueError as e:
            if _decoded_by_draccus():
                raise MUVLAConfigError(str(e)) from None
            raise

    def _check_values(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(
                f"--policy.stage={self.stage!r} is unknown: expected one of {_listed(STAGES)} "
                "(the paper's stages 1, 2, 3)"
            )
        if self.reward_weighting not in REWARD_WEIGHTINGS:
            raise ValueError(
                f"--policy.reward_weighting={self.reward_weighting!r} is unknown: expected one of "
                f"{_listed(REWARD_WEIGHTINGS)}"
            )
        if self.map_encoder not in MAP_ENCODERS:
            raise ValueError(
                f"--policy.map_encoder={self.map_encoder!r} is unknown: expected one of {_listed(MAP_ENCODERS)}"
            )
        if self.stage3_objective not in STAGE3_OBJECTIVES:
            raise ValueError(
                f"--policy.stage3_objective={self.stage3_objective!r} is unknown: expected one of "
                f"{_listed(STAGE3_OBJECTIVES)}"
            )
        if self.grpo_group_size < 2:
            raise ValueError(f"--policy.grpo_group_size={self.grpo_group_size} must be >= 2 (a group)")
        if not (self.grpo_clip > 0 and self.grpo_kl_weight >= 0 and self.grpo_temperature > 0):
            raise ValueError(
                f"--policy.grpo_clip={self.grpo_clip}, grpo_kl_weight={self.grpo_kl_weight} and "
                f"grpo_temperature={self.grpo_temperature} must be > 0, >= 0 and > 0"
            )
        if self.reward_type not in REWARD_TYPES:
            raise ValueError(
                f"--policy.reward_type={self.reward_type!r} is unknown: expected one of {_listed(REWARD_TYPES)}"
            )
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ValueError(
                f"--policy.n_action_steps={self.n_action_steps} must lie in [1, chunk_size={self.chunk_size}]"
            )
        if not (math.isfinite(self.action_temperature) and self.action_temperature >= 0):
            raise ValueError(
                f"--policy.action_temperature must be a finite number >= 0 (0: greedy), "
                f"got {self.action_temperature}"
            )
        if not (math.isfinite(self.stop_threshold) and 0 <= self.stop_threshold <= 1):
            raise ValueError(
                f"--policy.stop_threshold must lie in [0, 1] (0: STOP wherever it is the argmax), "
                f"got {self.stop_threshold}"
            )
        if self.feature_cache_mb < 0:
            raise ValueError(f"--policy.feature_cache_mb must be >= 0 (0: off), got {self.feature_cache_mb}")
        if self.n_history < 1:
            raise ValueError(f"--policy.n_history must be >= 1, got {self.n_history}")
        if not 0.0 <= self.text_loss_fraction <= 1.0:
            raise ValueError(f"--policy.text_loss_fraction must lie in [0, 1], got {self.text_loss_fraction}")
        if self.stage == "map_understanding" and not self.use_map:
            raise ValueError(
                "stage 'map_understanding' needs the map, but --policy.use_map is false: "
                "the 'map input off' ablation starts at stage behavior_cloning"
            )
        if self.stage == "map_understanding" and not (self.use_description or self.use_cot):
            raise ValueError(
                "stage 'map_understanding' needs a text target: --policy.use_description or --policy.use_cot"
            )
        if self.rtg_horizon < 1 or not 0.0 < self.rtg_gamma <= 1.0:
            raise ValueError(
                f"--policy.rtg_horizon >= 1 and --policy.rtg_gamma in (0, 1] needed, "
                f"got {self.rtg_horizon}, {self.rtg_gamma}"
            )

    # ------------------------------------------------------------------ features
    def validate_features(self) -> None:
        """Clear errors for datasets / checkpoints that cannot feed MUVLA (called by the policy)."""
        inputs = self.input_features or {}
        if RGB_KEY not in inputs:
            raise ValueError(
                f"MUVLA needs the RGB camera feature {RGB_KEY!r}; the input features are {sorted(inputs)}"
            )
        if self.use_map and MAP_KEY not in inputs:
            raise ValueError(
                f"MUVLA (use_map=True) needs the egocentric map image {MAP_KEY!r}, which this dataset lacks "
                f"(input features: {sorted(inputs)}). Build the stage datasets with "
                "dataset_scripts/build_stages.py, or train the 'map input off' ablation with --policy.use_map=false."
            )
        for key in (RGB_KEY, MAP_KEY):
            ft = inputs.get(key)
            if ft is not None and (ft.type is not FeatureType.VISUAL or len(ft.shape) != 3):
                raise ValueError(f"{key}: expected a VISUAL (C, H, W) feature, got {ft.type} {ft.shape}")
        action = (self.output_features or {}).get("action")
        if action is None:
            raise ValueError("MUVLA needs an 'action' output feature (the Habitat action id, float32 (1,))")
        if tuple(action.shape) != (1,):
            raise ValueError(
                f"'action' must hold one discrete Habitat id, shape (1,); got {tuple(action.shape)}"
            )

    @property
    def image_features(self) -> dict[str, PolicyFeature]:
        return {k: ft for k, ft in (self.input_features or {}).items() if ft.type is FeatureType.VISUAL}

    def map_settings(self) -> dict:
        """The MapConfig (lerobot_muvla.data.mapstream) the inference processor builds: each of its
        fields from this config's field of the same name with the map_ prefix."""
        return {name: getattr(self, field) for name, field in _map_fields().items()}

    def set_map_settings(self, settings: dict) -> None:
        """Copy a dataset's meta/muvla.json "map" block into the config (inverse of map_settings)."""
        names = _map_fields()
        unknown = set(settings) - set(names)
        if unknown:
            raise ValueError(f"unknown map settings {sorted(unknown)}; known: {sorted(names)}")
        for key, value in settings.items():
            setattr(self, names[key], value)

    # ------------------------------------------------------------------ presets
    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )

    # ------------------------------------------------------------------ delta indices
    @property
    def observation_delta_indices(self) -> list[int]:
        """Frames t-n_history..t for every observation.* key (RGB history; map/text use [:, -1])."""
        self._check_dataset_being_loaded()
        return list(range(-self.n_history, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        self._check_dataset_being_loaded()
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> list[int] | None:
        """Stage 3 reads R_t..R_{t+K-1} to form RTG_t; the other stages need no reward."""
        return list(range(self.rtg_horizon)) if self.stage == "reward_amplification" else None

    def _check_dataset_being_loaded(self) -> None:
        """Check the training dataset (lerobot_muvla/data/preflight.py) before LeRobot reads its
        data files, whose errors name neither the feature nor the file. lerobot-train's make_dataset
        asks ``resolve_delta_timestamps(cfg, ds_meta)`` for these indices right before it loads the
        data, after its metadata: the plugin's only look at the dataset that early, so the caller's
        ``ds_meta`` is read here. Once per dataset; MUVLAPolicy checks again with dataset_meta."""
        caller = sys._getframe(2)
        if caller.f_code.co_name != "resolve_delta_timestamps" or not str(
            caller.f_globals.get("__name__", "")
        ).startswith("lerobot."):
            return
        meta = caller.f_locals.get("ds_meta")
        if meta is None:
            return
        key = (self.stage, self.use_map, self.use_description, self.use_cot)
        try:
            if key in _CHECKED_DATASETS.get(meta, ()):
                return
        except TypeError:  # not weak-referenceable: check every time
            pass
        from lerobot_muvla.data.preflight import check_training_dataset  # local: keeps config import light

        check_training_dataset(self, meta)
        try:
            _CHECKED_DATASETS.setdefault(meta, set()).add(key)
        except TypeError:
            pass

    def network_kwargs(self) -> dict:
        """The MUVLANetworkConfig this config builds: every NetworkSettings field as set here, plus
        the reward head, which the stage and stage-3 objective decide."""
        import dataclasses

        kwargs = {f.name: getattr(self, f.name) for f in dataclasses.fields(NetworkSettings)}
        kwargs["with_reward_head"] = (
            self.stage == "reward_amplification" and self.use_reward_head and self.stage3_objective != "grpo"
        )
        return kwargs
