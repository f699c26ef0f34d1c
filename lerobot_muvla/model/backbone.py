"""The LLM: any Hugging Face causal LM driven by ``inputs_embeds``.

By default a small Llama-family model is built from a config with random init, so everything runs
offline on a CPU; ``llm_name_or_path`` names a pretrained model instead (a local directory, or a hub
id already in the local cache). The helpers below use only the generic PreTrainedModel API
(base_model, input/output embeddings), so any decoder-only architecture works.
"""

from __future__ import annotations

from pathlib import Path

import torch
from transformers import AutoConfig, AutoModelForCausalLM, PreTrainedModel

# Model types whose configs take the Llama field names used by build_llm.
LLAMA_FAMILY = ("llama", "qwen2", "qwen3", "mistral")


def build_llm(
    name_or_path: str | None = None,
    *,
    model_type: str = "llama",
    vocab_size: int = 704,
    hidden_size: int = 256,
    n_layers: int = 4,
    n_heads: int = 4,
    n_kv_heads: int | None = None,
    intermediate_size: int = 512,
    max_position_embeddings: int = 1024,
    special_token_ids: dict[str, int] | None = None,
    attn_implementation: str = "sdpa",
    dropout: float = 0.0,
) -> PreTrainedModel:
    """A pretrained causal LM from ``name_or_path``, else a fresh one of ``model_type`` from the sizes."""
    if name_or_path:
        if Path(name_or_path).exists() and not (Path(name_or_path) / "config.json").is_file():
            raise FileNotFoundError(f"llm_name_or_path {name_or_path!r} has no config.json")
        return AutoModelForCausalLM.from_pretrained(name_or_path, attn_implementation=attn_implementation)
    if model_type not in LLAMA_FAMILY:
        raise ValueError(
            f"llm_type {model_type!r} cannot be built from sizes; use one of {LLAMA_FAMILY} or llm_name_or_path"
        )
    config = AutoConfig.for_model(
        model_type,
        vocab_size=vocab_size,
        hidden_size=hidden_size,
        num_hidden_layers=n_layers,
        num_attention_heads=n_heads,
        num_key_value_heads=n_kv_heads or n_heads,
        intermediate_size=intermediate_size,
        max_position_embeddings=max_position_embeddings,
        tie_word_embeddings=True,
        attention_dropout=dropout,
        **(special_token_ids or {}),
    )
    return AutoModelForCausalLM.from_config(config, attn_implementation=attn_implementation)


def llm_hidden_size(llm: PreTrainedModel) -> int:
    return llm.get_input_embeddings().embedding_dim


def embed_tokens(llm: PreTrainedModel, ids: torch.Tensor) -> torch.Tensor:
    return llm.get_input_embeddings()(ids)


def decoder_forward(
    llm: PreTrainedModel,
    embeds: torch.Tensor,
    attention_mask: torch.Tensor | None,
    position_ids: torch.Tensor,
    past_key_values=None,
    use_cache: bool = False,
):
    """Final-layer (normed) hidden states (B, L, H) and the KV cache (None unless use_cache)."""
    out = llm.base_model(
        inputs_embeds=embeds,
        attention_mask=attention_mask,
        position_ids=position_ids,
        past_key_values=past_key_values,
        use_cache=use_cache,
    )
    return out.last_hidden_state, (out.past_key_values if use_cache else None)


def lm_logits(llm: PreTrainedModel, hidden: torch.Tensor) -> torch.Tensor:
    """Vocabulary logits from the LLM's own lm_head."""
    return llm.get_output_embeddings()(hidden)
