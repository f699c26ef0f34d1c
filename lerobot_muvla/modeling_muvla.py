"""MUVLAPolicy: LeRobot's policy interface around MUVLANetwork (lerobot_muvla/model/).

Batches (after processor_muvla's pre-processor), with history from ``observation_delta_indices``
[-3..0] and chunks from ``action_delta_indices`` [0..3]:

    observation.images.rgb       (B, 4, 3, H, W) float [0, 1]   frames t-3..t (+ _is_pad (B, 4))
    observation.images.map       (B, 4, 3, S, S)                the map at t is [:, -1]
    observation.language.tokens  (B, L) long (+ .attention_mask) the instruction, from ``task``
    observation.text.description_ids (B, 4, L_d) long           D_t at t is [:, -1], mask ids != 0
    observation.text.cot_ids     (B, 4, L_c) long               stage 1: the CoT at t is [:, -1]
    action                       (B, 4) float ids (+ action_is_pad (B, 4))
    augment.history_only         (B, 1) bool                    stage 2: a stop clip's history frame, no action loss
    next.reward                  (B, K) float (+ next.reward_is_pad)  stage 3: R_t..R_{t+K-1}

Stage objectives (``forward``): stage 1 the next-token loss on D_t and the CoT from the map alone;
stage 2 the teacher-forced action loss plus auxiliary D_t text; stage 3 the reward-weighted action
loss w(RTG_t) * L_BC plus lambda * the expectile loss of the reward head's RTG prediction.

At inference (``select_action``) only the current frame arrives (B, 3, H, W): the policy keeps the
last ``n_history`` frames itself and an action queue of ``n_action_steps``; ``reset()`` clears both
and tells the processor's online map that a new episode starts.
"""

from __future__ import annotations

import copy
import json
import logging
import math
from collections import deque
from pathlib import Path

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from torch import Tensor

from lerobot_muvla.configuration_muvla import (
    COT_IDS_KEY,
    DESCRIPTION_IDS_KEY,
    HISTORY_ONLY_KEY,
    MAP_KEY,
    REWARD_KEY,
    RGB_KEY,
    MUVLAConfig,
)
from lerobot_muvla.data.preflight import check_training_dataset
from lerobot_muvla.model.feature_cache import FrozenFeatureCache
from lerobot_muvla.model.losses import (
    chunk_match_rewards,
    expectile_loss,
    group_advantages,
    grpo_loss,
    reward_weights,
    rtg_from_rewards,
)
from lerobot_muvla.model.network import EncodedFrames, EncodedMap, MUVLANetwork, MUVLANetworkConfig

logger = logging.getLogger(__name__)


class MUVLAPolicy(PreTrainedPolicy):
    """MUVLA (map-understanding VLA) for ObjectNav; Habitat action ids out, as float (B, 1)."""

    config_class = MUVLAConfig
    name = "muvla"

    def __init__(self, config: MUVLAConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        if not isinstance(config, MUVLAConfig):
            kind = getattr(config, "type", type(config).__name__)
            raise TypeError(
                f"MUVLAPolicy needs a MUVLAConfig ('muvla' checkpoint), got a {type(config).__name__} "
                f"(type {kind!r}); load that checkpoint with its own policy class"
            )
        super().__init__(config)
        if dataset_meta is not None:
            check_training_dataset(config, dataset_meta)
        config.validate_features()
        self.config = config
        if dataset_meta is not None:
            self._adopt_dataset_settings(dataset_meta)
        self.model = MUVLANetwork(MUVLANetworkConfig(**config.network_kwargs()))
        self.model.set_stage(config.stage)
        self._feature_caches: dict[str, FrozenFeatureCache] | None = None  # built at the first batch
        self._grpo_reference: tuple[MUVLANetwork] | None = None  # GRPO's frozen stage-2 policy
        self._losses = {
            "map_understanding": self._map_understanding_loss,
            "behavior_cloning": self._behavior_cloning_loss,
            "reward_amplification": self._reward_amplification_loss,
        }
        self.reset()

    # ------------------------------------------------------------------ setup
    def _adopt_dataset_settings(self, dataset_meta) -> None:
        """Map settings from the dataset's meta/muvla.json, so inference maps as the data were built;
        in stage 3 also check that next.reward holds the reward type the config asks for."""
        root = getattr(dataset_meta, "root", None)
        path = Path(root) / "meta" / "muvla.json" if root is not None else None
        if path is None or not path.is_file():
            logger.warning("no meta/muvla.json in the dataset: the online map keeps the config's settings")
            return
        info = json.loads(path.read_text())
        if info.get("map"):
            self.config.set_map_settings(info["map"])
        stored = (info.get("reward") or {}).get("next.reward")
        if self.config.stage == "reward_amplification" and stored and stored != self.config.reward_type:
            raise ValueError(
                f"--policy.reward_type={self.config.reward_type!r}, but {path} says this dataset's "
                f"next.reward holds {stored!r}: rebuild stage 3 with "
                f"`dataset_scripts/build_stages.py --stages stage3 --reward {self.config.reward_type}` "
                "or set --policy.reward_type to match"
            )

    def get_optim_params(self) -> list[torch.nn.Parameter]:
        """Only what the stage trains (E_obs never does; see MUVLANetwork.set_stage)."""
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        """New episode: empty the frame history and action queue, and the processor's online map."""
        from lerobot_muvla.processor_muvla import signal_new_episode

        self._frames: deque[Tensor] = deque(maxlen=self.config.n_history + 1)
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.chunk_size)
        self._last_action: Tensor | None = None  # the decoder's first guess for the next chunk
        signal_new_episode()

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot loads non-strictly by default; a MUVLA checkpoint missing weights is an error
        (only the stage-3 reward head may be absent, when a stage-2 checkpoint continues)."""
        from safetensors.torch import load_model

        missing, unexpected = load_model(model, model_file, strict=False, device=map_location or "cpu")
        missing = [k for k in missing if not k.startswith("model.reward_head.")]
        if missing or unexpected:
            raise RuntimeError(
                f"{model_file} does not match this MUVLA config: missing {missing[:8]}"
                f"{' ...' if len(missing) > 8 else ''}, unexpected {unexpected[:8]}"
                f"{' ...' if len(unexpected) > 8 else ''}"
            )
        return model

    # ------------------------------------------------------------------ batch pieces
    def _frames_tensor(self, x: Tensor, size: int) -> Tensor:
        """uint8 or float images -> float in [0, 1] at size x size (datasets and envs may differ)."""
        if not x.is_floating_point():
            x = x.float() / 255.0
        if x.shape[-1] != size or x.shape[-2] != size:
            lead = x.shape[:-3]
            x = F.interpolate(
                x.reshape(-1, *x.shape[-3:]), size=(size, size), mode="bilinear", antialias=True
            )
            x = x.reshape(*lead, 3, size, size)
        return x

    def _instruction(self, batch: dict) -> tuple[Tensor, Tensor]:
        if OBS_LANGUAGE_TOKENS not in batch:
            if "task" not in batch:
                raise KeyError(
                    f"MUVLA needs the instruction: {OBS_LANGUAGE_TOKENS!r} (from the muvla pre-processor) "
                    "or 'task' strings in the batch"
                )
            from lerobot.processor.pipeline import TransitionKey

            from lerobot_muvla.processor_muvla import MUVLAInstructionTokenizerStep

            step = MUVLAInstructionTokenizerStep(
                self.config.instruction_max_length, self.config.tokenizer_name_or_path
            )
            out = step(
                {TransitionKey.OBSERVATION: {}, TransitionKey.COMPLEMENTARY_DATA: {"task": batch["task"]}}
            )
            obs = out[TransitionKey.OBSERVATION]
            device = next(self.parameters()).device
            return obs[OBS_LANGUAGE_TOKENS].to(device), obs[OBS_LANGUAGE_ATTENTION_MASK].to(device)
        ids = batch[OBS_LANGUAGE_TOKENS].long()
        mask = batch.get(OBS_LANGUAGE_ATTENTION_MASK)
        return ids, (ids != 0) if mask is None else mask.bool()

    def _map_image(self, batch: dict) -> Tensor | None:
        if not self.config.use_map:
            return None
        if MAP_KEY not in batch:
            raise KeyError(
                f"MUVLA needs {MAP_KEY!r}: from the dataset in training, from the muvla pre-processor's "
                f"online map at inference (which needs observation.depth/.semantic/.state); got {sorted(batch)}"
            )
        m = batch[MAP_KEY]
        m = m[:, -1] if m.ndim == 5 else m
        return self._frames_tensor(m, self.config.map_image_size)

    def _model_inputs(self, batch: dict) -> dict[str, Tensor]:
        """Network inputs from a training batch (rgb with history (B, n_history + 1, 3, H, W))."""
        n = self.config.n_history
        rgb = batch[RGB_KEY]
        if rgb.ndim != 5 or rgb.shape[1] != n + 1:
            raise ValueError(
                f"{RGB_KEY}: expected (B, {n + 1}, 3, H, W) from observation_delta_indices "
                f"{self.config.observation_delta_indices}, got {tuple(rgb.shape)}"
            )
        rgb = self._frames_tensor(rgb, self.config.image_size)
        pad = batch.get(f"{RGB_KEY}_is_pad")
        pad = torch.zeros(rgb.shape[:2], dtype=torch.bool, device=rgb.device) if pad is None else pad.bool()
        ids, mask = self._instruction(batch)
        inputs = {
            "rgb_history": rgb[:, :n],
            "history_pad": pad[:, :n],
            "rgb": rgb[:, n],
            "map_image": self._map_image(batch),
            "instruction_ids": ids,
            "instruction_mask": mask,
        }
        if self.training and self.config.feature_cache_mb > 0 and "index" in batch:
            self._use_feature_caches(inputs, rgb, pad, batch["index"])
        return inputs

    def _use_feature_caches(self, inputs: dict, rgb: Tensor, pad: Tensor, index: Tensor) -> None:
        """Replace images by frozen-encoder outputs, from the caches where a frame was seen before.

        Frame k of sample b is dataset frame index[b] - n + k. Padded slots (before the episode
        start: LeRobot repeats the first frame there) are neither looked up nor stored; they get
        zeros, which the Q-Former masks out exactly as it masks the padded images.
        """
        if self._feature_caches is None:
            budget = self.config.feature_cache_mb * 2**20
            self._feature_caches = {
                "obs": FrozenFeatureCache(budget // 2),
                "map": FrozenFeatureCache(budget // 2),
            }
        n = self.config.n_history
        index = index.reshape(-1).long().tolist()
        b = len(index)
        slots = [(i, k) for i in range(b) for k in range(n + 1) if not pad[i, k]]
        cache = self._feature_caches["obs"]
        feats = cache.lookup(
            [index[i] - n + k for i, k in slots],
            lambda pos: self.model.encode_frames(torch.stack([rgb[slots[j]] for j in pos])),
        )
        tokens = feats.new_zeros(b, n + 1, *feats.shape[1:])
        rows, cols = zip(*slots, strict=True)
        tokens[list(rows), list(cols)] = feats
        inputs["rgb_history"], inputs["rgb"] = EncodedFrames(tokens[:, :n]), EncodedFrames(tokens[:, n])
        map_encoder = self.model.map_encoder
        if inputs["map_image"] is not None and not any(p.requires_grad for p in map_encoder.parameters()):
            images = inputs["map_image"]

            def encode_maps(pos):
                with torch.no_grad():
                    return map_encoder(images[pos])

            inputs["map_image"] = EncodedMap(self._feature_caches["map"].lookup(index, encode_maps))

    @staticmethod
    def _action_targets(batch: dict) -> tuple[Tensor, Tensor | None]:
        """(B, K) action ids and their pad mask; a history-only frame's whole chunk counts as padding."""
        actions = batch[ACTION]
        if actions.ndim == 3:
            actions = actions.squeeze(-1)
        pad = batch.get(f"{ACTION}_is_pad")
        history_only = batch.get(HISTORY_ONLY_KEY)
        if history_only is not None:
            skip = history_only.reshape(actions.shape[0], -1)[:, -1:].bool()  # (B, 1)
            pad = skip.expand_as(actions) if pad is None else pad.bool() | skip
        return actions.round().long(), pad

    # ------------------------------------------------------------------ training
    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """The loss of the configured stage and loggable floats."""
        return self._losses[self.config.stage](batch)

    def _map_understanding_loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Stage 1: next-token loss on D_t (prompt: the instruction) and on the CoT (prompt: the
        instruction and <sep>), conditioned on the map alone (E_obs is not even run); the mean of
        the enabled targets (ablation switches use_description / use_cot)."""
        cfg = self.config
        ids, mask = self._instruction(batch)
        map_image = self._map_image(batch)
        obs = {}
        if cfg.map_understanding_with_obs:
            inputs = self._model_inputs(batch)
            obs = {k: inputs[k] for k in ("rgb_history", "history_pad", "rgb")}
        losses, info = [], {}
        for name, key, enabled in (
            ("description", DESCRIPTION_IDS_KEY, cfg.use_description),
            ("cot", COT_IDS_KEY, cfg.use_cot),
        ):
            if not enabled:
                continue
            target = self._text_target(batch, key, f"--policy.use_{name}=false")
            if target is None:
                continue
            prompt_ids, prompt_mask = (ids, mask) if name == "description" else self._cot_prompt(ids, mask)
            out = self.model.forward_text(map_image, prompt_ids, prompt_mask, *target, **obs)
            losses.append(out["loss"])
            info[f"loss_{name}"] = float(out["loss"].detach())
            info[f"{name}_token_accuracy"] = float(out["token_accuracy"])
        if not losses:
            raise ValueError("stage 1 batch has no text target: every description / CoT is empty")
        return torch.stack(losses).mean(), info

    def _text_target(self, batch: dict, key: str, switch: str) -> tuple[Tensor, Tensor] | None:
        """(ids, mask) of a text column at t, trimmed to the longest text; None if all empty."""
        if key not in batch:
            raise KeyError(
                f"stage {self.config.stage!r} needs {key!r}, which the batch lacks (got {sorted(batch)}); "
                f"build stage 1 with dataset_scripts/build_stages.py, or switch it off with {switch}"
            )
        ids = batch[key]
        ids = (ids[:, -1] if ids.ndim == 3 else ids).long()
        mask = ids != 0
        keep = mask.any(dim=0)
        if not bool(keep.any()):
            return None
        return ids[:, keep], mask[:, keep]

    def _cot_prompt(self, ids: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        """The instruction followed by <sep>: tells the LLM to reason (CoT) rather than describe."""
        sep = self.model.sep_token_id
        col = torch.full((ids.shape[0], 1), sep, dtype=ids.dtype, device=ids.device)
        return torch.cat([ids, col], dim=1), torch.cat(
            [mask.bool(), torch.ones_like(col, dtype=torch.bool)], 1
        )

    def _behavior_cloning_loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Stage 2: L_BC (teacher-forced CE on the next chunk_size actions) + w * L_text(D_t) on a
        fraction of the batch."""
        inputs = self._model_inputs(batch)
        actions, pad = self._action_targets(batch)
        out = self.model.forward_actions(**inputs, actions=actions, action_pad=pad)
        loss = out["loss"]
        info = {"loss_bc": float(out["loss"].detach()), "action_accuracy": float(out["accuracy"])}
        text = self._auxiliary_text_loss(batch, inputs)
        if text is not None:
            loss = loss + self.config.text_loss_weight * text["loss"]
            info["loss_text"] = float(text["loss"].detach())
            info["text_token_accuracy"] = float(text["token_accuracy"])
        return loss, info

    def _reward_amplification_loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Stage 3: mean_i w(RTG_i) * L_BC,i + lambda * L_expectile(RTG_hat, RTG), RTG_t from the
        next.reward window (gamma, padding past the episode end adds nothing). The instant-reward
        ablation uses R_t alone (K = 1). Auxiliary D_t text as in stage 2. With
        stage3_objective="grpo" the GRPO objective replaces it (_grpo_loss)."""
        cfg = self.config
        if cfg.stage3_objective == "grpo":
            return self._grpo_loss(batch)
        rtg = self.returns_to_go(batch)
        inputs = self._model_inputs(batch)
        actions, pad = self._action_targets(batch)
        out = self.model.forward_actions(**inputs, actions=actions, action_pad=pad)
        weights = reward_weights(rtg, cfg.reward_weighting)
        has_steps = (~pad).any(dim=1) if pad is not None else torch.ones_like(rtg, dtype=torch.bool)
        weighted = (weights * out["loss_per_sample"] * has_steps).sum() / has_steps.sum().clamp(min=1)
        loss = weighted
        info = {
            "loss_bc": float(out["loss"].detach()),
            "loss_weighted_bc": float(weighted.detach()),
            "action_accuracy": float(out["accuracy"]),
            "rtg_mean": float(rtg.mean()),
            "weight_mean": float(weights.mean()),
        }
        if "rtg" in out:
            loss_rtg = expectile_loss(out["rtg"], rtg, cfg.rtg_tau)
            loss = loss + cfg.rtg_lambda * loss_rtg
            info["loss_rtg"] = float(loss_rtg.detach())
            info["rtg_mae"] = float((out["rtg"].detach() - rtg).abs().mean())
        text = self._auxiliary_text_loss(batch, inputs)
        if text is not None:
            loss = loss + cfg.text_loss_weight * text["loss"]
            info["loss_text"] = float(text["loss"].detach())
        return loss, info

    def _grpo_loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Table 4's GRPO in place of stage 3, offline as in the paper: for each sample a group of
        grpo_group_size chunks drawn from the policy, each rewarded 0.25 per action equal to the
        dataset's (model/losses.py), advantages normalised within the group, and the clipped GRPO
        objective with a KL term to the frozen stage-2 policy. Auxiliary D_t text as in stage 2."""
        cfg = self.config
        inputs = self._model_inputs(batch)
        targets, pad = self._action_targets(batch)
        group = torch.arange(targets.shape[0], device=targets.device).repeat_interleave(cfg.grpo_group_size)
        group_inputs = {k: v if v is None else v[group] for k, v in inputs.items()}
        group_pad = None if pad is None else pad[group]
        sampled, old_logp = self.model.sample_chunks(group_inputs, cfg.grpo_temperature)
        rewards = chunk_match_rewards(sampled, targets[group], group_pad)
        advantages = group_advantages(rewards, cfg.grpo_group_size)
        logp = self.model.chunk_log_probs(group_inputs, sampled, cfg.grpo_temperature)
        with torch.no_grad():
            ref_logp = self._grpo_reference_network().chunk_log_probs(
                group_inputs, sampled, cfg.grpo_temperature
            )
        loss, info = grpo_loss(
            logp, old_logp, ref_logp, advantages, group_pad, cfg.grpo_clip, cfg.grpo_kl_weight
        )
        info.update(reward_mean=float(rewards.mean()), reward_max=float(rewards.max()))
        text = self._auxiliary_text_loss(batch, inputs)
        if text is not None:
            loss = loss + cfg.text_loss_weight * text["loss"]
            info["loss_text"] = float(text["loss"].detach())
        return loss, info

    def _grpo_reference_network(self) -> MUVLANetwork:
        """The policy GRPO's KL term holds the trained one to: a frozen copy of the network as it was
        at the first stage-3 step, i.e. the stage-2 checkpoint it continues (a resumed run copies the
        resumed weights). Held in a tuple, so it is neither a submodule nor in the checkpoint."""
        if self._grpo_reference is None:
            reference = copy.deepcopy(self.model).eval()
            reference.requires_grad_(False)
            self._grpo_reference = (reference,)
        return self._grpo_reference[0]

    def returns_to_go(self, batch: dict[str, Tensor]) -> Tensor:
        """RTG_t (B,) from next.reward (B, K) and its pad mask (episode end)."""
        if not isinstance(batch.get(REWARD_KEY), Tensor):  # LeRobot's processor fills in 0.0 when absent
            raise KeyError(
                f"stage reward_amplification needs the dataset feature {REWARD_KEY!r} (R_t..R_t+K-1 through "
                f"reward_delta_indices; built by dataset_scripts/build_stages.py as stage3); the batch has "
                f"{sorted(k for k, v in batch.items() if isinstance(v, Tensor))}"
            )
        rewards = batch[REWARD_KEY].float()
        pad = batch.get(f"{REWARD_KEY}_is_pad")
        if rewards.ndim == 1:
            rewards = rewards[:, None]
            pad = None if pad is None else pad.reshape(-1, 1)
        if rewards.shape[1] != self.config.rtg_horizon:
            raise ValueError(
                f"{REWARD_KEY}: expected (B, {self.config.rtg_horizon}) from reward_delta_indices, "
                f"got {tuple(rewards.shape)}"
            )
        if self.config.reward_type == "instant":
            rewards, pad = rewards[:, :1], None if pad is None else pad[:, :1]
        if not bool(torch.isfinite(rewards).all()):
            raise ValueError(
                f"{REWARD_KEY} holds non-finite values; run dataset_scripts/check.py on the dataset"
            )
        return rtg_from_rewards(rewards, self.config.rtg_gamma, pad)

    @torch.no_grad()
    def action_logits(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor | None]:
        """Teacher-forced chunk logits (B, K, A), the target ids (B, K) and their pad mask for a
        training-style batch: diagnostics (eval/input_use.py), no loss, no caches."""
        self._ensure_eval()
        actions, pad = self._action_targets(batch)
        inputs = self._model_inputs(batch)
        return self.model.forward_actions(**inputs, actions=actions, action_pad=pad)["logits"], actions, pad

    @torch.no_grad()
    def predict_rtg(self, batch: dict[str, Tensor]) -> Tensor:
        """The reward head's RTG estimate (B,) for a training-style batch: diagnostics only."""
        self._ensure_eval()
        return self.model.predict_rtg(**self._model_inputs(batch))

    def _auxiliary_text_loss(self, batch: dict, inputs: dict) -> dict | None:
        cfg = self.config
        if cfg.text_loss_weight <= 0 or cfg.text_loss_fraction <= 0 or DESCRIPTION_IDS_KEY not in batch:
            return None
        ids = batch[DESCRIPTION_IDS_KEY]
        ids = (ids[:, -1] if ids.ndim == 3 else ids).long()
        n = max(1, math.ceil(cfg.text_loss_fraction * ids.shape[0]))
        ids = ids[:n]
        mask = ids != 0
        keep = mask.any(dim=0)  # trim columns that are padding everywhere
        ids, mask = ids[:, keep], mask[:, keep]
        if ids.shape[1] == 0:
            return None
        return self.model.forward_text(
            map_image=None if inputs["map_image"] is None else inputs["map_image"][:n],
            prompt_ids=inputs["instruction_ids"][:n],
            prompt_mask=inputs["instruction_mask"][:n],
            target_ids=ids,
            target_mask=mask,
            rgb_history=inputs["rgb_history"][:n],
            history_pad=inputs["history_pad"][:n],
            rgb=inputs["rgb"][:n],
        )

    # ------------------------------------------------------------------ inference
    def _ensure_eval(self) -> None:
        """Switch to eval mode if needed: ``nn.Module.eval()`` walks every submodule (~2-3 ms here),
        too much to pay on each env step."""
        if self.training or self.model.training:
            self.eval()

    def _inference_inputs(self, batch: dict) -> dict:
        """Network inputs from the current frame and the policy's own history, as E_obs tokens:
        each frame was encoded once when it arrived (E_obs is frozen), not once per decision."""
        n = self.config.n_history
        frames = list(self._frames)
        current = frames[-1]
        past = frames[:-1][-n:]
        b = current.shape[0]
        missing = n - len(past)
        blank = torch.zeros_like(current)  # padded slots get exactly zero attention weight
        rgb_history = torch.stack([blank] * missing + past, dim=1)
        pad = torch.tensor([True] * missing + [False] * len(past), device=current.device).expand(b, n)
        ids, mask = self._instruction(batch)
        return {
            "rgb_history": EncodedFrames(rgb_history),
            "history_pad": pad,
            "rgb": EncodedFrames(current),
            "map_image": self._map_image(batch),
            "instruction_ids": ids,
            "instruction_mask": mask,
        }

    def _push_frame(self, batch: dict) -> None:
        """Encode the current frame (B, 3, H, W) with E_obs and remember its tokens."""
        rgb = batch[RGB_KEY]
        rgb = rgb[:, -1] if rgb.ndim == 5 else rgb
        rgb = self._frames_tensor(rgb, self.config.image_size)
        if self._frames and self._frames[-1].shape[0] != rgb.shape[0]:
            self.reset()  # a different number of envs: a different rollout
        self._frames.append(self.model.encode_frames(rgb))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, chunk_size, 1) float action ids (greedy unless action_temperature > 0). With a history batch (B, n+1, 3, H, W) it
        uses that history; otherwise the current frame and the policy's own history."""
        self._ensure_eval()
        if batch[RGB_KEY].ndim == 5:
            inputs = self._model_inputs(batch)
        else:
            if not self._frames:
                self._push_frame(batch)
            inputs = self._inference_inputs(batch)
        return (
            self.model.generate_actions(
                **inputs,
                temperature=self.config.action_temperature,
                stop_threshold=self.config.stop_threshold,
            )
            .float()
            .unsqueeze(-1)
        )

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor]) -> Tensor:
        """One action per env, (B, 1) float id; a new chunk every n_action_steps calls."""
        self._ensure_eval()
        self._push_frame(batch)
        if not self._action_queue:
            last = self._last_action
            chunk = self.model.generate_actions(  # (B, K)
                **self._inference_inputs(batch),
                temperature=self.config.action_temperature,
                stop_threshold=self.config.stop_threshold,
                guess=last if last is not None and last.shape[0] == batch[RGB_KEY].shape[0] else None,
            )
            for i in range(self.config.n_action_steps):
                self._action_queue.append(chunk[:, i])
        self._last_action = self._action_queue.popleft()
        return self._last_action.float().unsqueeze(-1)

    # ------------------------------------------------------------------ hub
    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """The card lerobot-train pushes: stage, data, measured metrics (lerobot_muvla.hub.model_card).
        LeRobot's own validates it against huggingface.co whatever HF_ENDPOINT says."""
        from lerobot_muvla.hub.model_card import training_push_card

        return training_push_card(self, dataset_repo_id, model_type, license, tags, cfg, dataset_meta)
