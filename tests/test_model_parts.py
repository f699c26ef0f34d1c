"""The network parts one by one: shapes, masking, packing, and the observation encoder's life cycle."""

import numpy as np
import pytest
import torch

from lerobot_muvla.model import obs_encoder as obs_encoder_module
from lerobot_muvla.model.fusion import MapObservationFusion
from lerobot_muvla.model.heads import ActionHead, RewardHead
from lerobot_muvla.model.map_encoder import ConvMapEncoder, MapEncoder, build_map_encoder
from lerobot_muvla.model.obs_encoder import (
    ConvObsEncoder,
    build_obs_encoder,
    load_obs_encoder,
    save_obs_encoder,
)
from lerobot_muvla.model.obs_pretrain import NUM_SEMANTIC_CLASSES, ObsPretrainDecoder, pretrain_obs_encoder
from lerobot_muvla.model.projector import Projector
from lerobot_muvla.model.qformer import HistoryQFormer
from lerobot_muvla.model.sequence import pack_segments
from tests.model_helpers import torch_threads


@pytest.fixture(autouse=True)
def _one_thread():
    with torch_threads(1):
        yield


def test_part_shapes_for_the_default_sizes():
    torch.manual_seed(0)
    rgb = torch.rand(2, 3, 128, 128)
    obs = ConvObsEncoder(128)
    tokens = obs(rgb)
    assert tokens.shape == (2, 64, 128) and (obs.grid_size, obs.feature_dim) == (8, 128)
    assert MapEncoder(128, 16, 128, depth=3).forward(rgb).shape == (2, 64, 128)
    history = torch.randn(2, 3, 64, 128)
    assert HistoryQFormer(128, 64, n_frames=3, n_queries=8).forward(
        history, torch.zeros(2, 3, dtype=torch.bool)
    ).shape == (2, 8, 128)
    fused = MapObservationFusion(128, 96, n_tokens=24).forward(
        torch.randn(2, 24, 128), torch.randn(2, 64, 96)
    )
    assert fused.shape == (2, 24, 96)
    assert Projector(96, 256)(fused).shape == (2, 24, 256)
    head = ActionHead(256)
    assert head.teacher_forcing_inputs(torch.tensor([[1, 2, 3, 0]])).shape == (1, 4, 256)
    assert head(torch.randn(2, 4, 256)).shape == (2, 4, 4)
    assert RewardHead(256)(torch.randn(5, 256)).shape == (5,)


def test_conv_map_encoder_gives_the_vits_token_grid_and_keeps_where_things_are():
    """map_encoder="conv": the same (B, 64, dim) tokens as the ViT, and a mark moved across the map
    changes the tokens around it, not those far away (its features are local)."""
    torch.manual_seed(0)
    conv = build_map_encoder("conv", 128, 16, 96, depth=3, n_heads=4, mlp_ratio=4.0, dropout=0.0).eval()
    assert isinstance(conv, ConvMapEncoder)
    blank = torch.zeros(1, 3, 128, 128)
    marked = blank.clone()
    marked[:, 0, 8:16, 8:16] = 1.0  # a red square in patch (0, 0)
    with torch.no_grad():
        tokens, tokens_marked = conv(blank), conv(marked)
    assert tokens.shape == (1, 64, 96)
    change = (tokens_marked - tokens).norm(dim=-1).view(8, 8)
    assert change[0, 0] > 0 and change[0, 0] == change.max()
    assert torch.count_nonzero(change[4:, 4:]) == 0  # beyond the receptive field
    for bad, message in (
        (dict(image_size=96, patch_size=24), "patch_size 4"),
        (dict(image_size=100), "multiple"),
    ):
        with pytest.raises(ValueError, match=message):
            ConvMapEncoder(**{"image_size": 128, "patch_size": 16, **bad})
    with pytest.raises(ValueError, match="unknown map_encoder 'resnet'"):
        build_map_encoder("resnet", 128, 16, 96, 3, 4, 4.0, 0.0)


def test_qformer_output_does_not_depend_on_padded_frames():
    torch.manual_seed(0)
    qformer = HistoryQFormer(32, 16, n_frames=3, n_queries=4, depth=2, n_heads=2).eval()
    history = torch.randn(3, 3, 16, 32)
    pad = torch.tensor([[True, False, False], [True, True, False], [True, True, True]])
    changed = history.clone()
    changed[pad] = torch.randn_like(changed[pad]) * 100
    out, out_changed = qformer(history, pad), qformer(changed, pad)
    assert torch.allclose(out, out_changed, atol=1e-6)
    assert torch.isfinite(out).all()
    # All frames missing: every such sample gets the same (history-free) summary.
    assert torch.allclose(
        qformer(torch.randn(2, 3, 16, 32), torch.ones(2, 3, dtype=torch.bool))[0], out[2], atol=1e-6
    )
    # ...and real frames do change it.
    assert not torch.allclose(qformer(history, torch.zeros(3, 3, dtype=torch.bool)), out, atol=1e-3)


def test_fusion_without_map_has_no_cross_attention():
    fusion = MapObservationFusion(16, 32, n_tokens=5, depth=2, use_map=False)
    assert not any("cross" in name or "memory" in name for name, _ in fusion.named_parameters())
    assert fusion(torch.randn(2, 5, 16)).shape == (2, 5, 32)
    with pytest.raises(ValueError, match="use_map=False"):
        fusion(torch.randn(2, 5, 16), torch.randn(2, 7, 32))
    with pytest.raises(ValueError, match="needs map tokens"):
        MapObservationFusion(16, 32, n_tokens=5)(torch.randn(2, 5, 16))


def test_packing_removes_holes_and_keeps_order():
    b, h = 2, 1
    seg_a = torch.tensor([[[1.0], [2.0]], [[5.0], [6.0]]])
    seg_b = torch.tensor([[[3.0], [0.0]], [[7.0], [8.0]]])
    seg_c = torch.tensor([[[4.0]], [[9.0]]])
    valid_b = torch.tensor([[True, False], [True, True]])
    left = pack_segments([(seg_a, None), (seg_b, valid_b), (seg_c, None)], align="left")
    assert left.embeds[..., 0].tolist() == [[1, 2, 3, 4, 0], [5, 6, 7, 8, 9]]
    assert left.valid.tolist() == [[True] * 4 + [False], [True] * 5]
    assert left.position_ids[1].tolist() == [0, 1, 2, 3, 4] and left.position_ids[0, :4].tolist() == [
        0,
        1,
        2,
        3,
    ]
    assert left.source_to_packed[:, 4].tolist() == [3, 4]  # where seg_c landed
    right = pack_segments([(seg_a, None), (seg_b, valid_b), (seg_c, None)], align="right")
    assert right.embeds[0, 1:, 0].tolist() == [1, 2, 3, 4] and bool(right.valid[0, 0]) is False
    assert right.position_ids[0, 1:].tolist() == [0, 1, 2, 3]
    assert right.gather(torch.arange(5).expand(b, 5)[..., None])[0, :, 0].tolist() == [3, 0, 1, 2, 4]
    assert h == 1


def _synthetic_frames(n: int, size: int, seed: int):
    """Frames of four quadrants, each one class drawn in that class's colour, at a class-given depth."""
    rng = np.random.default_rng(seed)
    palette = rng.integers(0, 256, size=(NUM_SEMANTIC_CLASSES, 3))
    classes = rng.integers(0, NUM_SEMANTIC_CLASSES, size=(n, 2, 2))
    semantic = np.repeat(np.repeat(classes, size // 2, axis=1), size // 2, axis=2)
    return palette[semantic].astype(np.uint8), semantic, (0.5 + 0.3 * semantic).astype(np.float32)


def test_pretraining_lowers_the_dense_loss(capsys):
    rgb, semantic, depth = _synthetic_frames(96, 32, seed=0)
    result = pretrain_obs_encoder(
        rgb, semantic, depth, encoder=ConvObsEncoder(32), steps=200, batch_size=16, lr=3e-3
    )
    assert result.last_loss < 0.3 * result.first_loss, (result.first_loss, result.last_loss)
    assert not result.encoder.training and isinstance(result.decoder, ObsPretrainDecoder)
    assert "obs encoder pretraining: 200 steps" in capsys.readouterr().out
    with pytest.raises(ValueError, match="semantic and/or depth"):
        pretrain_obs_encoder(rgb)


def test_save_and_load_obs_encoder_round_trip(tmp_path):
    torch.manual_seed(0)
    encoder = ConvObsEncoder(64).eval()
    path = save_obs_encoder(encoder, tmp_path / "enc" / "obs.safetensors")
    loaded = load_obs_encoder(path).eval()
    x = torch.rand(2, 3, 64, 64)
    assert torch.equal(encoder(x), loaded(x)) and loaded.image_size == 64
    assert build_obs_encoder("muvla_cnn", 64, path).state_dict().keys() == encoder.state_dict().keys()
    with pytest.raises(ValueError, match="built for 64px"):
        build_obs_encoder("muvla_cnn", 128, path)
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(1)}, str(tmp_path / "foreign.safetensors"))
    with pytest.raises(ValueError, match="not written by save_obs_encoder"):
        load_obs_encoder(tmp_path / "foreign.safetensors")


def test_default_obs_encoder_weights_must_exist(tmp_path, monkeypatch):
    monkeypatch.setattr(obs_encoder_module, "SHIPPED_OBS_ENCODER", tmp_path / "missing.safetensors")
    with pytest.raises(FileNotFoundError, match="Pretrain them"):
        build_obs_encoder("muvla_cnn", 128, "default")
    with pytest.raises(ValueError, match="unknown obs_encoder"):
        build_obs_encoder("timm:vit", 128)


def test_torchvision_encoder_loads_only_local_weights(tmp_path, monkeypatch):
    torchvision = pytest.importorskip("torchvision")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        build_obs_encoder("torchvision:resnet18", 128, "default")
    path = obs_encoder_module.torchvision_weights_path("resnet18")
    path.parent.mkdir(parents=True)
    torch.manual_seed(0)
    reference = torchvision.models.resnet18(weights=None)
    torch.save(reference.state_dict(), path)
    encoder = build_obs_encoder("torchvision:resnet18", 128, "default").eval()
    assert torch.equal(encoder.trunk[0].weight, reference.conv1.weight)
    assert encoder(torch.rand(1, 3, 128, 128)).shape == (1, 64, 256)
