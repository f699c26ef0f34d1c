"""MUVLANetwork: E_obs, E_map, G_H, F, P, the LLM and the heads, assembled (paper §Model Architecture).

Plain torch: the LeRobot policy (modeling_muvla.py) wraps it, builds its MUVLANetworkConfig from
the settings the policy config inherits, and feeds it batches. Token sequence seen by the LLM:

    actions:  [<bos>] [P(F(G_H(history) ++ E_obs(current), E_map(map)))] [instruction] [start, a_0, a_1, a_2]
    text:     [<bos>] [P(E_map(map))  or the fused tokens above]          [prompt]      [target] [<eos>]

The hidden state at action position i gives the logits of a_i (teacher forcing on A_<i); the one
at the start position (everything but the actions) is the pooled state the reward head reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from lerobot_muvla.constants import ACTION_MOVE_FORWARD, ACTION_STOP, NUM_ACTIONS, STAGES
from lerobot_muvla.model.backbone import build_llm, decoder_forward, embed_tokens, llm_hidden_size, lm_logits
from lerobot_muvla.model.fusion import MapObservationFusion
from lerobot_muvla.model.heads import ActionHead, RewardHead
from lerobot_muvla.model.losses import bc_loss
from lerobot_muvla.model.map_encoder import build_map_encoder
from lerobot_muvla.model.obs_encoder import build_obs_encoder
from lerobot_muvla.model.projector import Projector
from lerobot_muvla.model.qformer import HistoryQFormer
from lerobot_muvla.model.sequence import pack_segments
from lerobot_muvla.model.settings import NetworkSettings
from lerobot_muvla.model.tokenizer import load_tokenizer

PARTS: tuple[str, ...] = (
    "obs_encoder",
    "map_encoder",
    "qformer",
    "fusion",
    "projector",
    "llm",
    "action_head",
    "reward_head",
)
# What trains in each stage (paper); everything else is frozen. E_obs never trains.
TRAINABLE_PARTS: dict[str, tuple[str, ...]] = {
    "map_understanding": ("map_encoder", "projector", "llm"),
    "behavior_cloning": ("qformer", "fusion", "projector", "llm", "action_head"),
    "reward_amplification": ("qformer", "fusion", "projector", "llm", "action_head", "reward_head"),
}
IGNORE_INDEX = -100


@dataclass
class MUVLANetworkConfig(NetworkSettings):
    """NetworkSettings (model/settings.py, the sizes the policy config shares) plus what only the
    network decides: the action count and whether F_reward is built (the policy decides it by stage)."""

    n_actions: int = NUM_ACTIONS
    with_reward_head: bool = False  # stage 3 adds F_reward

    def validate(self) -> None:
        for name in (
            "image_size",
            "map_image_size",
            "n_history",
            "chunk_size",
            "n_actions",
            "current_obs_pool",
            "history_obs_pool",
            "qformer_queries",
            "llm_hidden_size",
            "llm_layers",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"MUVLANetworkConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"MUVLANetworkConfig.dropout must lie in [0, 1), got {self.dropout}")


class _Encoded:
    """Outputs of a frozen encoder standing in for its input images (same batch dimension)."""

    def __init__(self, tokens: torch.Tensor):
        self.tokens = tokens

    @property
    def shape(self) -> torch.Size:
        return self.tokens.shape

    def __getitem__(self, index):
        return type(self)(self.tokens[index])


class EncodedFrames(_Encoded):
    """Frames already passed through E_obs: (..., g*g, obs_dim) grid tokens, unpooled.

    E_obs is frozen, so a frame's tokens never change: at inference the policy encodes each frame
    once when it arrives, and in training a cache keyed by dataset frame skips frames seen before.
    Accepted wherever ``rgb`` / ``rgb_history`` images are.
    """


class EncodedMap(_Encoded):
    """Map images already passed through E_map: (B, n_patches, map_dim). Only valid while E_map is
    frozen (stages 2 and 3); accepted wherever ``map_image`` is."""


def _check_images(name: str, x: torch.Tensor, shape: tuple) -> torch.Tensor:
    """Clear errors for the usual input mistakes (uint8 / HWC / wrong size), naming the argument."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise TypeError(f"{name}: expected float images in [0, 1], got dtype {x.dtype}")
    if x.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, x.shape, strict=True)):
        want = "(" + ", ".join("B" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {tuple(x.shape)}")
    return x


def choose_actions(
    logits: torch.Tensor, temperature: float = 0.0, stop_id: int = ACTION_STOP, stop_threshold: float = 0.0
) -> torch.Tensor:
    """Action ids from logits (..., A). ``temperature`` 0: argmax. > 0: the movement actions are
    drawn from softmax(logits / temperature) over them (torch's global RNG), which lets a policy
    that sees the same frame again (pressed against a wall) act differently. STOP, which ends an
    episode for good, is chosen only where it is the argmax and its probability (softmax at
    temperature 1) is at least ``stop_threshold``; elsewhere the best (or drawn) move is taken, so a
    policy that stops too readily away from the goal can be made to stop only when it is sure."""
    greedy = logits.argmax(-1)
    if temperature <= 0 and stop_threshold <= 0:
        return greedy
    stop = greedy == stop_id
    if stop_threshold > 0:
        stop = stop & (logits.softmax(-1)[..., stop_id] >= stop_threshold)
    moves = torch.cat([logits[..., :stop_id], logits[..., stop_id + 1 :]], dim=-1)
    if temperature <= 0:
        chosen = moves.argmax(-1)
    else:
        probs = (moves / temperature).softmax(-1).reshape(-1, moves.shape[-1])
        chosen = torch.multinomial(probs, 1).view(greedy.shape)
    chosen = chosen + (chosen >= stop_id).long()  # back to ids with STOP in its place
    return torch.where(stop, torch.full_like(greedy, stop_id), chosen)


def _accepted_steps(predicted: torch.Tensor, guessed_inputs: torch.Tensor | None) -> int:
    """How many of a call's chosen actions (B, n) stand: the first always; each next one while the
    guessed input (B, n - 1) it was read after equals the action chosen before it, in every sample."""
    accepted = 1
    n_guessed = 0 if guessed_inputs is None else guessed_inputs.shape[1]
    while accepted <= n_guessed and bool(
        (predicted[:, accepted - 1] == guessed_inputs[:, accepted - 1]).all()
    ):
        accepted += 1
    return accepted


class MUVLANetwork(nn.Module):
    """The MUVLA network. Submodule names are the checkpoint-prefix contract (see PARTS)."""

    def __init__(self, cfg: MUVLANetworkConfig | None = None):
        super().__init__()
        cfg = cfg or MUVLANetworkConfig()
        cfg.validate()
        self.cfg = cfg
        tokenizer = load_tokenizer(cfg.tokenizer_name_or_path)
        self.pad_token_id = tokenizer.pad_token_id
        self.bos_token_id = tokenizer.bos_token_id
        self.eos_token_id = tokenizer.eos_token_id
        self.sep_token_id = tokenizer.sep_token_id
        vocab_size = cfg.vocab_size or -(-len(tokenizer) // 64) * 64

        self.obs_encoder = build_obs_encoder(cfg.obs_encoder, cfg.image_size, cfg.obs_encoder_weights)
        obs_dim, grid = self.obs_encoder.feature_dim, self.obs_encoder.grid_size
        for name in ("current_obs_pool", "history_obs_pool"):
            if grid % getattr(cfg, name):
                raise ValueError(f"{name} {getattr(cfg, name)} does not divide the {grid}x{grid} token grid")
        self.n_current_tokens = (grid // cfg.current_obs_pool) ** 2
        self.map_encoder = (
            build_map_encoder(
                cfg.map_encoder,
                cfg.map_image_size,
                cfg.map_patch_size,
                cfg.map_dim,
                cfg.map_layers,
                cfg.map_heads,
                cfg.mlp_ratio,
                cfg.dropout,
            )
            if cfg.use_map
            else None
        )
        self.qformer = HistoryQFormer(
            obs_dim,
            (grid // cfg.history_obs_pool) ** 2,
            cfg.n_history,
            cfg.qformer_queries,
            cfg.qformer_layers,
            cfg.qformer_heads,
            cfg.mlp_ratio,
            cfg.dropout,
        )
        self.fusion = MapObservationFusion(
            obs_dim,
            cfg.map_dim,
            cfg.qformer_queries + self.n_current_tokens,
            cfg.fusion_layers,
            cfg.fusion_heads,
            cfg.use_map,
            cfg.mlp_ratio,
            cfg.dropout,
        )
        self.llm = build_llm(
            cfg.llm_name_or_path,
            model_type=cfg.llm_type,
            vocab_size=vocab_size,
            hidden_size=cfg.llm_hidden_size,
            n_layers=cfg.llm_layers,
            n_heads=cfg.llm_heads,
            n_kv_heads=cfg.llm_kv_heads,
            intermediate_size=cfg.llm_intermediate_size,
            max_position_embeddings=cfg.llm_max_position_embeddings,
            special_token_ids={
                "pad_token_id": self.pad_token_id,
                "bos_token_id": self.bos_token_id,
                "eos_token_id": self.eos_token_id,
            },
            attn_implementation=cfg.llm_attn_implementation,
            dropout=cfg.dropout,
        )
        if self.llm.get_input_embeddings().num_embeddings < len(tokenizer):
            raise ValueError(
                f"the LLM has {self.llm.get_input_embeddings().num_embeddings} token embeddings, "
                f"fewer than the tokenizer's {len(tokenizer)} tokens"
            )
        hidden = llm_hidden_size(self.llm)
        self.projector = Projector(cfg.map_dim, hidden)
        self.action_head = ActionHead(hidden, cfg.n_actions)
        self.reward_head = RewardHead(hidden, cfg.reward_head_hidden) if cfg.with_reward_head else None
        self.stage: str | None = None
        self._frozen: set[str] = set()
        self._freeze(("obs_encoder",))

    # ------------------------------------------------------------------ stages and freezing
    def enable_reward_head(self) -> RewardHead:
        """Add F_reward (stage 3 continuing from a stage-2 network); a no-op when it exists."""
        if self.reward_head is None:
            p = next(self.llm.parameters())
            head = RewardHead(llm_hidden_size(self.llm), self.cfg.reward_head_hidden)
            self.reward_head = head.to(device=p.device, dtype=p.dtype)
            self.cfg.with_reward_head = True
            if self.stage is not None:
                self.set_stage(self.stage)
        return self.reward_head

    def trainable_parts(self, stage: str) -> tuple[str, ...]:
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; expected one of {STAGES}")
        if stage == "map_understanding" and not self.cfg.use_map:
            raise ValueError("stage 'map_understanding' needs the map: use_map is False")
        parts = TRAINABLE_PARTS[stage]
        if stage == "map_understanding" and self.cfg.map_understanding_with_obs:
            parts = (*parts, "qformer", "fusion")
        if stage != "map_understanding" and self.cfg.train_map_encoder and self.cfg.use_map:
            parts = ("map_encoder", *parts)
        return parts

    def set_stage(self, stage: str) -> None:
        """Freeze what the stage does not train (requires_grad False, kept in eval mode)."""
        trainable = self.trainable_parts(stage)
        self.stage = stage
        self._freeze(tuple(p for p in PARTS if p not in trainable))

    def _freeze(self, frozen: tuple[str, ...]) -> None:
        self._frozen = set(frozen) | {"obs_encoder"}
        for name in PARTS:
            part = getattr(self, name)
            if part is None:
                continue
            part.requires_grad_(name not in self._frozen)
        self.train(self.training)

    def train(self, mode: bool = True):
        super().train(mode)
        for name in self._frozen:
            part = getattr(self, name, None)
            if part is not None:
                part.eval()
        return self

    def parameter_counts(self) -> dict[str, int]:
        return {
            name: sum(p.numel() for p in getattr(self, name).parameters())
            for name in PARTS
            if getattr(self, name) is not None
        }

    # ------------------------------------------------------------------ encoders
    def encode_observations(
        self, rgb_history: torch.Tensor, history_pad: torch.Tensor, rgb: torch.Tensor
    ) -> torch.Tensor:
        """F_obs = [G_H(E_obs(history)), pooled E_obs(current)]: (B, n_queries + n_current_tokens, obs_dim)."""
        cfg = self.cfg
        b = rgb.shape[0]
        if history_pad.shape != (b, cfg.n_history):
            raise ValueError(
                f"history_pad: expected shape ({b}, {cfg.n_history}), got {tuple(history_pad.shape)}"
            )
        if isinstance(rgb, EncodedFrames) != isinstance(rgb_history, EncodedFrames):
            raise TypeError("rgb and rgb_history must both be images or both be EncodedFrames")
        if isinstance(rgb, EncodedFrames):
            grid, dim = self.obs_encoder.grid_size**2, self.obs_encoder.feature_dim
            for name, x, shape in (
                ("rgb", rgb, (b, grid, dim)),
                ("rgb_history", rgb_history, (b, cfg.n_history, grid, dim)),
            ):
                if tuple(x.shape) != shape:
                    raise ValueError(f"{name}: expected EncodedFrames of shape {shape}, got {tuple(x.shape)}")
            tokens = torch.cat([rgb_history.tokens.flatten(0, 1), rgb.tokens], dim=0)
        else:
            s = cfg.image_size
            rgb = _check_images("rgb", rgb, (None, 3, s, s))
            rgb_history = _check_images("rgb_history", rgb_history, (b, cfg.n_history, 3, s, s))
            # History frames first (sample-major, oldest first), then the current ones: one encoder call.
            tokens = self.encode_frames(torch.cat([rgb_history.flatten(0, 1), rgb], dim=0))
        history = self._pool_grid(tokens[: b * cfg.n_history], cfg.history_obs_pool)
        history = self.qformer(history.view(b, cfg.n_history, *history.shape[1:]), history_pad)
        return torch.cat([history, self._pool_grid(tokens[b * cfg.n_history :], cfg.current_obs_pool)], dim=1)

    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """E_obs(frames): (N, 3, s, s) float images -> (N, g*g, obs_dim) tokens, without gradient
        (E_obs is frozen in every stage)."""
        s = self.cfg.image_size
        frames = _check_images("frames", frames, (None, 3, s, s))
        with torch.no_grad():
            return self.obs_encoder(frames)

    def _pool_grid(self, tokens: torch.Tensor, k: int) -> torch.Tensor:
        """Average-pool (N, g*g, D) row-major grid tokens by k in each direction."""
        if k == 1:
            return tokens
        n, _, d = tokens.shape
        g = self.obs_encoder.grid_size
        grid = tokens.transpose(1, 2).reshape(n, d, g, g)
        return F.avg_pool2d(grid, k).flatten(2).transpose(1, 2)

    def encode_map(
        self, map_image: torch.Tensor | None, batch_size: int | None = None
    ) -> torch.Tensor | None:
        """E_map(map): (B, n_patches, map_dim), or None when the map input is switched off."""
        if not self.cfg.use_map:
            return None
        if map_image is None:
            raise ValueError("map_image is required (use_map is True)")
        if isinstance(map_image, EncodedMap):
            if self.map_encoder.training and any(p.requires_grad for p in self.map_encoder.parameters()):
                raise ValueError("EncodedMap given while E_map trains (stage 1): pass the map images")
            return map_image.tokens
        s = self.cfg.map_image_size
        return self.map_encoder(_check_images("map_image", map_image, (batch_size, 3, s, s)))

    def multimodal_tokens(self, map_image=None, rgb_history=None, history_pad=None, rgb=None) -> torch.Tensor:
        """LLM-space visual tokens: P(F(F_obs, F_map)) with observations, P(F_map) without (stage 1)."""
        if rgb is None:
            if rgb_history is not None:
                raise ValueError("rgb_history was given without rgb")
            if not self.cfg.use_map:
                raise ValueError("without observations the network needs the map, but use_map is False")
            return self.projector(self.encode_map(map_image))
        if rgb_history is None or history_pad is None:
            raise ValueError("rgb_history and history_pad are required with rgb")
        obs = self.encode_observations(rgb_history, history_pad, rgb)
        return self.projector(self.fusion(obs, self.encode_map(map_image, obs.shape[0])))

    # ------------------------------------------------------------------ sequence pieces
    def _text_segment(self, ids: torch.Tensor | None, mask: torch.Tensor | None, name: str):
        if ids is None:
            return None
        if ids.ndim != 2 or ids.dtype != torch.long:
            raise ValueError(f"{name}: expected (B, L) long token ids, got {tuple(ids.shape)} {ids.dtype}")
        if mask is None:
            mask = torch.ones_like(ids, dtype=torch.bool)
        elif mask.shape != ids.shape:
            raise ValueError(f"{name} mask: expected shape {tuple(ids.shape)}, got {tuple(mask.shape)}")
        return embed_tokens(self.llm, ids), mask.bool()

    def _prefix_segments(self, mm: torch.Tensor, ids, mask, name: str) -> list:
        b = mm.shape[0]
        segments = []
        if self.bos_token_id is not None:
            bos = torch.full((b, 1), self.bos_token_id, dtype=torch.long, device=mm.device)
            segments.append((embed_tokens(self.llm, bos), None))
        segments.append((mm, None))
        text = self._text_segment(ids, mask, name)
        if text is not None:
            if text[0].shape[0] != b:
                raise ValueError(f"{name}: batch size {text[0].shape[0]}, images have {b}")
            segments.append(text)
        return segments

    def _check_actions(
        self, actions: torch.Tensor, action_pad: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        k = self.cfg.chunk_size
        if actions.ndim != 2 or actions.shape[1] != k:
            raise ValueError(f"actions: expected shape (B, {k}), got {tuple(actions.shape)}")
        pad = torch.zeros_like(actions, dtype=torch.bool) if action_pad is None else action_pad.bool()
        if pad.shape != actions.shape:
            raise ValueError(f"action_pad: expected shape {tuple(actions.shape)}, got {tuple(pad.shape)}")
        actions = actions.long()
        bad = ((actions < 0) | (actions >= self.cfg.n_actions)) & ~pad
        if bool(bad.any()):
            raise ValueError(f"actions: ids must lie in [0, {self.cfg.n_actions - 1}] at non-padded steps")
        # Padded steps sit at the end of a chunk, so under causal attention they only feed later padded steps.
        return actions.masked_fill(pad, 0), pad

    # ------------------------------------------------------------------ actions
    def forward_actions(
        self,
        rgb_history: torch.Tensor,
        history_pad: torch.Tensor,
        rgb: torch.Tensor,
        map_image: torch.Tensor | None,
        instruction_ids: torch.Tensor,
        instruction_mask: torch.Tensor | None,
        actions: torch.Tensor,
        action_pad: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Teacher-forced chunk: logits (B, K, A), loss_per_sample (B,), loss, accuracy, pooled (B, H)
        [, rtg (B,) with the reward head]."""
        actions, pad = self._check_actions(actions, action_pad)
        mm = self.multimodal_tokens(map_image, rgb_history, history_pad, rgb)
        segments = self._prefix_segments(mm, instruction_ids, instruction_mask, "instruction_ids")
        first_action = sum(e.shape[1] for e, _ in segments)
        segments.append((self.action_head.teacher_forcing_inputs(actions), None))
        seq = pack_segments(segments, align="left")
        hidden, _ = decoder_forward(self.llm, seq.embeds, seq.attention_mask, seq.position_ids)
        columns = seq.source_to_packed[:, first_action : first_action + self.cfg.chunk_size]
        action_hidden = torch.gather(hidden, 1, columns[..., None].expand(-1, -1, hidden.shape[-1]))
        logits, pooled = self.action_head(action_hidden), action_hidden[:, 0]
        valid = ~pad
        correct = ((logits.argmax(-1) == actions) & valid).sum()
        out = {
            "logits": logits,
            "loss_per_sample": bc_loss(logits, actions, pad, reduction="none"),
            "loss": bc_loss(logits, actions, pad, reduction="mean"),
            "accuracy": correct.float() / valid.sum().clamp(min=1),
            "pooled": pooled,
        }
        if self.reward_head is not None:
            out["rtg"] = self.reward_head(pooled)
        return out

    def chunk_log_probs(self, inputs: dict, actions: torch.Tensor, temperature: float = 1.0) -> torch.Tensor:
        """(B, K) log-probabilities of given chunks under softmax(logits / temperature), teacher-forced
        (``inputs``: forward_actions' arguments but the actions); differentiable."""
        logits = self.forward_actions(**inputs, actions=actions)["logits"]
        logp = F.log_softmax(logits.float() / temperature, dim=-1)
        return logp.gather(-1, actions[..., None]).squeeze(-1)

    @torch.no_grad()
    def sample_chunks(self, inputs: dict, temperature: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Chunks drawn from the policy: a_k ~ softmax(logits_k / temperature) given a_<k, every
        action STOP included (GRPO's rollouts; acting uses generate_actions). (B, K) ids and their
        (B, K) log-probabilities. K teacher-forced passes, each drawing one more step: the chunk is
        causal, so the steps not drawn yet do not change the logits of those drawn."""
        b, k = inputs["instruction_ids"].shape[0], self.cfg.chunk_size
        device = inputs["instruction_ids"].device
        actions = torch.full((b, k), ACTION_MOVE_FORWARD, dtype=torch.long, device=device)
        logp = torch.empty(b, k, device=device)
        for step in range(k):
            logits = self.forward_actions(**inputs, actions=actions)["logits"][:, step].float()
            step_logp = F.log_softmax(logits / temperature, dim=-1)
            actions[:, step] = torch.multinomial(step_logp.exp(), 1).squeeze(-1)
            logp[:, step] = step_logp.gather(-1, actions[:, step : step + 1]).squeeze(-1)
        return actions, logp

    def _decision_prefix(
        self, rgb_history, history_pad, rgb, map_image, instruction_ids, instruction_mask, guesses=None
    ):
        """[bos, multimodal, instruction, start step (, guessed action inputs)], padding on the left
        (every sample ends together)."""
        mm = self.multimodal_tokens(map_image, rgb_history, history_pad, rgb)
        segments = self._prefix_segments(mm, instruction_ids, instruction_mask, "instruction_ids")
        segments.append((self.action_head.start_inputs(mm.shape[0], mm.device), None))
        if guesses is not None:
            segments.append((self.action_head.embed(guesses), None))
        return pack_segments(segments, align="right")

    @torch.inference_mode()
    def generate_actions(
        self,
        rgb_history: torch.Tensor,
        history_pad: torch.Tensor,
        rgb: torch.Tensor,
        map_image: torch.Tensor | None,
        instruction_ids: torch.Tensor,
        instruction_mask: torch.Tensor | None = None,
        return_logits: bool = False,
        speculate: bool = True,
        temperature: float = 0.0,
        guess: torch.Tensor | None = None,
        stop_threshold: float = 0.0,
    ):
        """Decoding of the next chunk: (B, K) long [, logits (B, K, A)]; greedy unless
        ``temperature`` > 0, STOP only at probability >= ``stop_threshold`` (see choose_actions).

        Exact greedy, with fewer LLM calls than one per step. Each LLM call reads the logits of
        several steps at once, their inputs being guesses that one action repeats (navigation
        chunks mostly do: "forward, forward, forward"), and keeps the steps whose guessed inputs
        turned out right; the KV cache is cropped back before the next call. The prefix call
        already carries K-1 guessed inputs, all ``guess`` (B,) (default: move_forward; the policy
        passes the action it took last); later calls feed the last decided action and repeat it.
        A chunk of K repeats of ``guess`` costs 1 LLM call, a chunk that repeats another action 2,
        the worst case K, as plain decoding (``speculate=False``: one step per call, no guesses).
        All give the same actions. With sampling the same holds in distribution: a position's draw
        is kept only if every guessed input before it equals the action drawn there, so it was
        drawn from the right conditional.
        """
        head, k = self.action_head, self.cfg.chunk_size
        b = instruction_ids.shape[0]
        n_guess = k - 1 if speculate else 0
        guesses = None
        if n_guess:
            if guess is None:
                guess = torch.full((b,), ACTION_MOVE_FORWARD, dtype=torch.long, device=instruction_ids.device)
            elif guess.shape != (b,):
                raise ValueError(f"guess: expected shape ({b},), got {tuple(guess.shape)}")
            guesses = guess.long()[:, None].expand(b, n_guess)
        seq = self._decision_prefix(
            rgb_history, history_pad, rgb, map_image, instruction_ids, instruction_mask, guesses
        )
        hidden, cache = decoder_forward(
            self.llm, seq.embeds, seq.attention_mask, seq.position_ids, use_cache=True
        )
        prefix_len = seq.valid.shape[1] - n_guess  # up to and including the start step
        prefix_valid = seq.valid[:, :prefix_len]
        start_position = seq.position_ids[:, prefix_len - 1 : prefix_len]
        step_logits = head(hidden[:, prefix_len - 1 :])  # (B, 1 + n_guess, A)
        predicted = choose_actions(step_logits, temperature, stop_threshold=stop_threshold)
        accepted = _accepted_steps(predicted, guesses)
        logits = step_logits.new_empty(b, k, step_logits.shape[-1])
        actions = torch.empty(b, k, dtype=torch.long, device=step_logits.device)
        logits[:, :accepted], actions[:, :accepted] = step_logits[:, :accepted], predicted[:, :accepted]
        done = accepted  # a_0 .. a_{done-1} are decided for every sample
        while done < k:
            n_new = k - done if speculate else 1
            inputs = actions[:, done - 1 : done].expand(b, n_new)  # [a_{done-1}, guess, guess, ...]
            cache.crop(prefix_len + done - 1)  # keep only the inputs of decided steps
            valid = torch.cat([prefix_valid, prefix_valid.new_ones(b, done - 1 + n_new)], dim=1)
            positions = start_position + done + torch.arange(n_new, device=actions.device)
            mask = None if bool(valid.all()) else valid.long()
            hidden, cache = decoder_forward(
                self.llm, head.embed(inputs), mask, positions, cache, use_cache=True
            )
            step_logits = head(hidden)  # position j predicts a_{done+j}, if the guesses before it held
            predicted = choose_actions(step_logits, temperature, stop_threshold=stop_threshold)
            accepted = _accepted_steps(predicted, inputs[:, 1:])
            logits[:, done : done + accepted] = step_logits[:, :accepted]
            actions[:, done : done + accepted] = predicted[:, :accepted]
            done += accepted
        return (actions, logits) if return_logits else actions

    def predict_rtg(self, rgb_history, history_pad, rgb, map_image, instruction_ids, instruction_mask=None):
        """F_reward on the pooled state (the start position): (B,) predicted RTG."""
        if self.reward_head is None:
            raise RuntimeError("this network has no reward head (with_reward_head=False)")
        seq = self._decision_prefix(
            rgb_history, history_pad, rgb, map_image, instruction_ids, instruction_mask
        )
        hidden, _ = decoder_forward(self.llm, seq.embeds, seq.attention_mask, seq.position_ids)
        return self.reward_head(hidden[:, -1])

    # ------------------------------------------------------------------ text
    def forward_text(
        self,
        map_image: torch.Tensor | None,
        prompt_ids: torch.Tensor | None,
        prompt_mask: torch.Tensor | None,
        target_ids: torch.Tensor,
        target_mask: torch.Tensor | None,
        rgb_history: torch.Tensor | None = None,
        history_pad: torch.Tensor | None = None,
        rgb: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Next-token loss on target + <eos> (map description / CoT) with the LLM's lm_head.

        Conditioned on the map alone unless observations are given. Returns loss (mean over target
        tokens), loss_per_sample (B,), token_accuracy and n_tokens.
        """
        mm = self.multimodal_tokens(map_image, rgb_history, history_pad, rgb)
        b = mm.shape[0]
        segments = self._prefix_segments(mm, prompt_ids, prompt_mask, "prompt_ids")
        n_prefix = sum(e.shape[1] for e, _ in segments)
        target = self._text_segment(target_ids, target_mask, "target_ids")
        eos = torch.full((b, 1), self.eos_token_id, dtype=torch.long, device=mm.device)
        segments += [target, (embed_tokens(self.llm, eos), None)]
        labels = torch.cat(
            [
                torch.full((b, n_prefix), IGNORE_INDEX, dtype=torch.long, device=mm.device),
                target_ids.masked_fill(~target[1], IGNORE_INDEX),
                eos,
            ],
            dim=1,
        )
        seq = pack_segments(segments, align="left")
        labels = seq.gather(labels).masked_fill(~seq.valid, IGNORE_INDEX)
        hidden, _ = decoder_forward(self.llm, seq.embeds, seq.attention_mask, seq.position_ids)
        next_labels = labels[:, 1:]
        selected = next_labels != IGNORE_INDEX
        logits = lm_logits(self.llm, hidden[:, :-1][selected])
        token_loss = F.cross_entropy(logits.float(), next_labels[selected], reduction="none")
        sample = selected.nonzero()[:, 0]
        n_per_sample = selected.sum(dim=1)
        per_sample = torch.zeros(b, device=mm.device).index_add_(0, sample, token_loss) / n_per_sample.clamp(
            min=1
        )
        return {
            "loss": token_loss.mean(),
            "loss_per_sample": per_sample,
            "token_accuracy": (logits.argmax(-1) == next_labels[selected]).float().mean(),
            "n_tokens": n_per_sample.sum(),
        }

    @torch.inference_mode()
    def generate_text(
        self,
        map_image: torch.Tensor | None,
        prompt_ids: torch.Tensor | None = None,
        prompt_mask: torch.Tensor | None = None,
        max_new_tokens: int = 128,
        rgb_history: torch.Tensor | None = None,
        history_pad: torch.Tensor | None = None,
        rgb: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Greedy text after [map (+obs), prompt]: (B, T) ids ending with <eos>, then <pad>."""
        mm = self.multimodal_tokens(map_image, rgb_history, history_pad, rgb)
        seq = pack_segments(self._prefix_segments(mm, prompt_ids, prompt_mask, "prompt_ids"), align="right")
        hidden, cache = decoder_forward(
            self.llm, seq.embeds, seq.attention_mask, seq.position_ids, use_cache=True
        )
        valid, position = seq.valid, seq.position_ids[:, -1:]
        finished = torch.zeros(mm.shape[0], dtype=torch.bool, device=mm.device)
        tokens = []
        for step in range(max_new_tokens):
            token = lm_logits(self.llm, hidden[:, -1]).argmax(-1)
            tokens.append(token.masked_fill(finished, self.pad_token_id))
            finished |= token == self.eos_token_id
            if bool(finished.all()) or step == max_new_tokens - 1:
                break
            valid = torch.cat([valid, valid.new_ones(valid.shape[0], 1)], dim=1)
            position = position + 1
            mask = None if bool(valid.all()) else valid.long()
            hidden, cache = decoder_forward(
                self.llm, embed_tokens(self.llm, token[:, None]), mask, position, cache, use_cache=True
            )
        return torch.stack(tokens, dim=1)
