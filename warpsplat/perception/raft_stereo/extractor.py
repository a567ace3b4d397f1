"""Feature and context encoders of RAFT-Stereo (module names as in the reference's ``core/extractor.py``,
so that its state dicts load): residual blocks over three (or five) resolutions."""

from __future__ import annotations

import torch
from torch import nn


def norm_layer(kind: str, channels: int) -> nn.Module:
    """The normalisation ``kind`` ("group", "batch", "instance", "none") for ``channels`` channels."""
    if kind == "group":
        return nn.GroupNorm(num_groups=max(1, channels // 8), num_channels=channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    if kind == "instance":
        return nn.InstanceNorm2d(channels)
    if kind == "none":
        return nn.Sequential()
    raise ValueError(f"norm_fn must be group, batch, instance or none, got {kind!r}")


class ResidualBlock(nn.Module):
    """Two 3x3 convs with normalisation and a (strided 1x1) shortcut.  # [B, Cin, H, W] -> [B, C, H/s, W/s]"""

    def __init__(self, in_planes: int, planes: int, norm_fn: str = "group", stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_planes, planes, kernel_size=3, padding=1, stride=stride)
        self.conv2 = nn.Conv2d(planes, planes, kernel_size=3, padding=1)
        self.relu = nn.ReLU(inplace=True)
        self.norm1 = norm_layer(norm_fn, planes)
        self.norm2 = norm_layer(norm_fn, planes)
        if stride == 1 and in_planes == planes:
            self.downsample = None
        else:
            self.norm3 = norm_layer(norm_fn, planes)
            self.downsample = nn.Sequential(nn.Conv2d(in_planes, planes, kernel_size=1, stride=stride), self.norm3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.relu(self.norm1(self.conv1(x)))
        y = self.relu(self.norm2(self.conv2(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return self.relu(x + y)


class _Stem(nn.Module):
    """7x7 conv + three residual stages (64, 96, 128 channels) down to 1 / 2^downsample."""

    def __init__(self, norm_fn: str, downsample: int):
        super().__init__()
        self.norm_fn = norm_fn
        self.norm1 = norm_layer(norm_fn, 64)
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=1 + (downsample > 2), padding=3)
        self.relu1 = nn.ReLU(inplace=True)
        self.in_planes = 64
        self.layer1 = self._make_layer(64, stride=1)
        self.layer2 = self._make_layer(96, stride=1 + (downsample > 1))
        self.layer3 = self._make_layer(128, stride=1 + (downsample > 0))

    def _make_layer(self, dim: int, stride: int) -> nn.Sequential:
        layer = nn.Sequential(ResidualBlock(self.in_planes, dim, self.norm_fn, stride),
                              ResidualBlock(dim, dim, self.norm_fn, 1))
        self.in_planes = dim
        return layer

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, (nn.BatchNorm2d, nn.InstanceNorm2d, nn.GroupNorm)) and m.weight is not None:
                nn.init.constant_(m.weight, 1)
                nn.init.constant_(m.bias, 0)

    def stem(self, x: torch.Tensor) -> torch.Tensor:
        x = self.relu1(self.norm1(self.conv1(x)))
        return self.layer3(self.layer2(self.layer1(x)))


class BasicEncoder(_Stem):
    """Matching features (``fnet``): stem + 1x1 conv to ``output_dim``.  # [B, 3, H, W] -> [B, D, H/f, W/f]"""

    def __init__(self, output_dim: int = 128, norm_fn: str = "batch", downsample: int = 3):
        super().__init__(norm_fn, downsample)
        self.conv2 = nn.Conv2d(128, output_dim, kernel_size=1)
        self._init_weights()

    def forward(self, x):
        """``x`` a tensor, or a list/tuple of two (left, right) run as one batch and split again."""
        pair = isinstance(x, (tuple, list))
        if pair:
            x = torch.cat(x, dim=0)
        x = self.conv2(self.stem(x))
        return x.split(x.shape[0] // 2, dim=0) if pair else x


class MultiBasicEncoder(_Stem):
    """Context features (``cnet``) at 1/f, 1/2f, 1/4f: for each level a list of ``len(output_dim)``
    maps (the GRU's initial state and its context input). ``output_dim[k]`` lists the widths per level
    as ``[1/4f, 1/2f, 1/f]`` (the reference's order). Levels beyond ``levels`` are not built."""

    def __init__(self, output_dim=((128, 128, 128),), norm_fn: str = "batch", downsample: int = 3, levels: int = 3):
        super().__init__(norm_fn, downsample)
        self.levels = levels
        if levels > 1:
            self.layer4 = self._make_layer(128, stride=2)
        if levels > 2:
            self.layer5 = self._make_layer(128, stride=2)
        head = lambda dim: nn.Sequential(ResidualBlock(128, 128, norm_fn, stride=1), nn.Conv2d(128, dim, 3, padding=1))  # noqa: E731
        self.outputs08 = nn.ModuleList([head(dim[2]) for dim in output_dim])
        if levels > 1:
            self.outputs16 = nn.ModuleList([head(dim[1]) for dim in output_dim])
        if levels > 2:
            self.outputs32 = nn.ModuleList([nn.Conv2d(128, dim[0], 3, padding=1) for dim in output_dim])
        self._init_weights()

    def forward(self, x: torch.Tensor, dual_inp: bool = False, num_layers: int = 3):
        """Per level a list of maps; with ``dual_inp`` ``x`` is (left; right) stacked on the batch and the
        shared stem features of both come last (the context uses the left half only)."""
        x = self.stem(x)
        v = x
        if dual_inp:
            x = x[: x.shape[0] // 2]
        out = [[f(x) for f in self.outputs08]]
        if num_layers > 1:
            x = self.layer4(x)
            out.append([f(x) for f in self.outputs16])
        if num_layers > 2:
            x = self.layer5(x)
            out.append([f(x) for f in self.outputs32])
        return (*out, v) if dual_inp else tuple(out)
