"""Network building blocks: the push-embedding CNNs, attention, residual attention (Eqs. 4-5)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from pushbot.errors import CheckpointError

FEATURES = 256


class ResidualBlock(nn.Module):
    """A ResNet basic block with GroupNorm (batch-independent, so DDP equals one process)."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.norm1 = nn.GroupNorm(min(8, cout), cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.norm2 = nn.GroupNorm(min(8, cout), cout)
        self.skip = nn.Conv2d(cin, cout, 1, stride, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.norm1(self.conv1(x)))
        return torch.relu(self.norm2(self.conv2(y)) + self.skip(x))


class SmallResNet(nn.Module):
    """ResNet-style encoder trained from scratch: stem + stride-2 residual blocks."""

    def __init__(self, in_channels: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, widths[0], 3, 2, 1, bias=False),
            nn.GroupNorm(min(8, widths[0]), widths[0]),
            nn.ReLU(),
        )
        self.blocks = nn.Sequential(
            *[ResidualBlock(widths[i], widths[i + 1], 2) for i in range(len(widths) - 1)]
        )
        self.out_channels = widths[-1]
        self.stride = 2 ** len(widths)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(self.stem(x))


class FrozenBatchNorm(nn.BatchNorm2d):
    """BatchNorm that always uses its stored statistics (pretrained; same on every DDP rank)."""

    def train(self, mode: bool = True) -> FrozenBatchNorm:
        super().train(False)
        return self


class Bottleneck(nn.Module):
    """torchvision's ResNet50 bottleneck, with its parameter names, so its weights load."""

    def __init__(self, cin: int, width: int, downsample: bool) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, width, 1, bias=False)
        self.bn1 = FrozenBatchNorm(width)
        self.conv2 = nn.Conv2d(width, width, 3, 1, 1, bias=False)
        self.bn2 = FrozenBatchNorm(width)
        self.conv3 = nn.Conv2d(width, width * 4, 1, bias=False)
        self.bn3 = FrozenBatchNorm(width * 4)
        self.downsample = (
            nn.Sequential(nn.Conv2d(cin, width * 4, 1, bias=False), FrozenBatchNorm(width * 4))
            if downsample
            else None
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        y = torch.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return torch.relu(y + (x if self.downsample is None else self.downsample(x)))


class ResNet50Stem(nn.Module):
    """The first layers of ResNet50 (conv1, bn1, relu, maxpool, layer1), the paper's CNN base."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = FrozenBatchNorm(64)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = nn.Sequential(
            Bottleneck(64, 64, True), Bottleneck(256, 64, False), Bottleneck(256, 64, False)
        )
        self.out_channels = 256
        self.stride = 4

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer1(self.maxpool(torch.relu(self.bn1(self.conv1(x)))))


def load_resnet50_weights(stem: ResNet50Stem, path: Path) -> int:
    """Initialise ``stem`` from a local torchvision ResNet50 state-dict file; returns tensors set.

    Only ``conv1``, ``bn1`` and ``layer1`` are used; the file is read with ``weights_only``.
    """
    try:
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many types for a bad file
        raise CheckpointError(f"{path}: not a readable torch weight file ({err})") from err
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: expected a ResNet50 state dict")
    own = stem.state_dict()
    wanted = {k: v for k, v in state.items() if k in own}
    missing = sorted(set(own) - set(wanted))
    if missing:
        raise CheckpointError(
            f"{path}: not a torchvision ResNet50 state dict (missing {missing[0]}"
            f"{f' and {len(missing) - 1} more' if len(missing) > 1 else ''})"
        )
    for key, value in wanted.items():
        if tuple(value.shape) != tuple(own[key].shape):
            raise CheckpointError(
                f"{path}: {key} has shape {tuple(value.shape)}, "
                f"ResNet50 has {tuple(own[key].shape)}"
            )
    stem.load_state_dict(wanted)
    return len(wanted)


class PushEncoder(nn.Module):
    """CNN over stacked (mask, start map, end map) -> a 256-D push feature f_d (paper Fig. 5a).

    A 1x1 convolution and one fully connected layer sit on top of the backbone, as in the paper.
    """

    def __init__(
        self, crop_px: int, backbone: str = "small", widths: tuple[int, ...] = (16, 32, 64)
    ) -> None:
        super().__init__()
        if backbone == "small":
            self.backbone: nn.Module = SmallResNet(3, widths)
        elif backbone == "resnet50":
            self.backbone = ResNet50Stem()
        else:
            raise CheckpointError(f"unknown backbone {backbone!r} (small, resnet50)")
        side = -(-crop_px // self.backbone.stride)
        self.reduce = nn.Conv2d(self.backbone.out_channels, 32, 1)
        self.fc = nn.Linear(32 * side * side, FEATURES)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        lead = images.shape[:-3]
        x = images.reshape(-1, *images.shape[-3:]).contiguous(memory_format=torch.channels_last)
        x = self.backbone(x)
        x = torch.relu(self.reduce(x)).flatten(1)
        return torch.relu(self.fc(x)).reshape(*lead, FEATURES)


def mlp(*sizes: int, last_activation: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ResidualAttention(nn.Module):
    """Eqs. 4-5: ``tanh(W [f1, f2] + b) * f2 + f1``."""

    def __init__(self, features: int = FEATURES) -> None:
        super().__init__()
        self.gate = nn.Linear(2 * features, features)

    def forward(self, f1: torch.Tensor, f2: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.gate(torch.cat([f1, f2], -1))) * f2 + f1


class AttentionBlock(nn.Module):
    """Multi-head attention with a residual connection, layer norm and a feed-forward layer."""

    def __init__(self, features: int = FEATURES, heads: int = 4) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(features, heads, batch_first=True)
        self.norm1 = nn.LayerNorm(features)
        self.ff = mlp(features, features, features, last_activation=False)
        self.norm2 = nn.LayerNorm(features)

    def forward(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        x = self.norm1(q + self.attn(q, k, v, need_weights=False)[0])
        return self.norm2(x + self.ff(x))


class GaussianHead(nn.Module):
    """Mean and std of (dx, dy, dθ); std = softplus + a floor, so it is > 0 everywhere."""

    MIN_STD = 0.01

    def __init__(self, features: int = FEATURES) -> None:
        super().__init__()
        self.net = mlp(features, features, 6, last_activation=False)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(h)
        return out[..., :3], nn.functional.softplus(out[..., 3:]) + self.MIN_STD
