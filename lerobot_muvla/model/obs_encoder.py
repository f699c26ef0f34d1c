"""E_obs: the pretrained, always-frozen observation encoder, RGB frame -> grid of feature tokens.

The default is a small CNN pretrained on the simulator's own frames (see obs_pretrain.py) and shipped
as safetensors in lerobot_muvla/assets/obs_encoder/. A torchvision ResNet trunk can replace it when its
ImageNet weights are already on disk: nothing is ever downloaded here.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from lerobot_muvla.model.settings import DEFAULT_OBS_ENCODER

SHIPPED_OBS_ENCODER = (
    Path(__file__).resolve().parent.parent / "assets" / "obs_encoder" / "obs_encoder.safetensors"
)
_METADATA_KEY = "muvla_obs_encoder"
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


class ObservationEncoder(nn.Module):
    """Common interface: (B, 3, H, W) float in [0, 1] -> (B, grid_size**2, feature_dim), row-major grid."""

    feature_dim: int
    grid_size: int
    image_size: int

    def __init__(self):
        super().__init__()
        # Non-persistent: constants, not weights, so checkpoints hold only learned tensors.
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    @property
    def n_tokens(self) -> int:
        return self.grid_size**2

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised image -> (B, feature_dim, grid, grid)."""
        raise NotImplementedError

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        return self.features((rgb - self.mean) / self.std).flatten(2).transpose(1, 2)


def _conv_norm_relu(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
    padding = kernel // 2 if kernel % 2 else 0
    return [nn.Conv2d(c_in, c_out, kernel, stride, padding, bias=False), nn.BatchNorm2d(c_out), nn.ReLU()]


class InvertedResidual(nn.Module):
    """Expand (1x1), depthwise 3x3, project (1x1), plus a skip (MobileNetV2): depth at the coarse
    grid for a quarter of the FLOPs of a plain 3x3 residual block."""

    def __init__(self, channels: int, expansion: int = 2):
        super().__init__()
        inner = channels * expansion
        self.body = nn.Sequential(
            *_conv_norm_relu(channels, inner, 1, 1),
            nn.Conv2d(inner, inner, 3, 1, 1, groups=inner, bias=False),
            nn.BatchNorm2d(inner),
            nn.ReLU(),
            nn.Conv2d(inner, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class ConvObsEncoder(ObservationEncoder):
    """Patchify stem (stride 4), two stride-2 stages, two inverted residuals: 128x128 -> 8x8 tokens.

    BatchNorm, not GroupNorm: normalising over space would erase the absolute colour of uniform
    regions (walls, floor, a large object). Once pretrained the encoder only runs in eval mode, where
    BatchNorm is a fixed per-channel affine map, so no frame can influence another's features.
    """

    def __init__(self, image_size: int = 128, widths: tuple[int, ...] = (32, 64, 128), n_res_blocks: int = 2):
        super().__init__()
        stride = 4 * 2 ** (len(widths) - 1)
        if image_size % stride:
            raise ValueError(f"obs image_size {image_size} is not a multiple of the encoder stride {stride}")
        self.image_size = image_size
        self.widths = tuple(int(w) for w in widths)
        self.n_res_blocks = n_res_blocks
        self.feature_dim = self.widths[-1]
        self.grid_size = image_size // stride
        layers = _conv_norm_relu(3, self.widths[0], 4, 4)
        for c_in, c_out in zip(self.widths[:-1], self.widths[1:], strict=True):
            layers += _conv_norm_relu(c_in, c_out, 3, 2)
        layers += [InvertedResidual(self.feature_dim) for _ in range(n_res_blocks)]
        self.net = nn.Sequential(*layers)

    def spec(self) -> dict:
        return {
            "kind": DEFAULT_OBS_ENCODER,
            "image_size": self.image_size,
            "widths": list(self.widths),
            "n_res_blocks": self.n_res_blocks,
        }

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class TorchvisionResNetEncoder(ObservationEncoder):
    """A torchvision ResNet cut after layer3 (stride 16: 128x128 -> 8x8), with locally stored weights."""

    def __init__(self, arch: str, image_size: int, weights_path: str | Path | None):
        super().__init__()
        import torchvision

        if not arch.startswith("resnet"):
            raise ValueError(f"obs_encoder 'torchvision:{arch}': only torchvision ResNets are supported")
        if image_size % 16:
            raise ValueError(f"obs image_size {image_size} is not a multiple of the ResNet stride 16")
        net = torchvision.models.get_model(arch, weights=None)
        if weights_path is not None:
            state = torch.load(weights_path, map_location="cpu", weights_only=True)
            net.load_state_dict(state)
        self.trunk = nn.Sequential(
            net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2, net.layer3
        )
        self.image_size = image_size
        self.grid_size = image_size // 16
        self.feature_dim = net.layer4[0].conv1.in_channels

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.trunk(x)


def torchvision_weights_path(arch: str) -> Path:
    """Where torch.hub keeps the default ImageNet checkpoint of ``arch`` (a lookup, not a download)."""
    import torchvision

    url = torchvision.models.get_model_weights(arch).DEFAULT.url
    return Path(torch.hub.get_dir()) / "checkpoints" / os.path.basename(url)


def save_obs_encoder(encoder: ConvObsEncoder, path: str | Path) -> Path:
    """Write the encoder weights and architecture as one safetensors file (atomic rename)."""
    if not isinstance(encoder, ConvObsEncoder):
        raise TypeError(f"save_obs_encoder saves a ConvObsEncoder, got {type(encoder).__name__}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    state = {k: v.detach().cpu().contiguous() for k, v in encoder.state_dict().items()}
    save_file(state, str(tmp), metadata={_METADATA_KEY: json.dumps(encoder.spec())})
    os.replace(tmp, path)
    return path


def load_obs_encoder(path: str | Path) -> ConvObsEncoder:
    """Rebuild a ConvObsEncoder from a file written by save_obs_encoder."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"observation encoder weights not found: {path}")
    with safe_open(str(path), framework="pt") as f:
        meta = (f.metadata() or {}).get(_METADATA_KEY)
    if meta is None:
        raise ValueError(f"{path} has no '{_METADATA_KEY}' metadata: not written by save_obs_encoder")
    spec = json.loads(meta)
    encoder = ConvObsEncoder(spec["image_size"], tuple(spec["widths"]), spec["n_res_blocks"])
    encoder.load_state_dict(load_file(str(path)))
    return encoder


def build_obs_encoder(
    name: str, image_size: int, weights: str | Path | None = "default"
) -> ObservationEncoder:
    """The encoder named by the config.

    ``name``: "muvla_cnn" (ours) or "torchvision:<resnet arch>". ``weights``: "default" = the shipped
    file (muvla_cnn) or torch.hub's cached ImageNet checkpoint (torchvision); a path = that file;
    None = random init, which is only meaningful for unit tests (the encoder is never trained here).
    """
    if name == DEFAULT_OBS_ENCODER:
        if weights is None:
            return ConvObsEncoder(image_size)
        path = SHIPPED_OBS_ENCODER if weights == "default" else Path(weights)
        if not path.is_file():
            raise FileNotFoundError(
                f"observation encoder weights not found at {path}. Pretrain them on simulator frames with "
                "lerobot_muvla.model.obs_pretrain.pretrain_obs_encoder and save_obs_encoder, or pass "
                "obs_encoder_weights=None for an untrained encoder (tests only)."
            )
        encoder = load_obs_encoder(path)
        if encoder.image_size != image_size:
            raise ValueError(
                f"{path} was built for {encoder.image_size}px frames, the config says {image_size}px"
            )
        return encoder
    if name.startswith("torchvision:"):
        arch = name.split(":", 1)[1]
        path = None
        if weights is not None:
            path = torchvision_weights_path(arch) if weights == "default" else Path(weights)
            if not path.is_file():
                raise FileNotFoundError(
                    f"weights for obs_encoder {name!r} not found at {path}; nothing is downloaded at run time. "
                    f"Copy the torchvision checkpoint there (or set TORCH_HOME), or pass obs_encoder_weights=<file>."
                )
        return TorchvisionResNetEncoder(arch, image_size, path)
    raise ValueError(
        f"unknown obs_encoder {name!r}; expected {DEFAULT_OBS_ENCODER!r} or 'torchvision:<resnet arch>'"
    )
