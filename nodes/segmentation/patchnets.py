"""The two patch classifiers of the two-stage pipeline (thesis 2.2.1), fully convolutional.

sNet (15x15 patch: one conv + max-pool + local response normalization + FC) validates
NDVI vegetation pixels; cNet (61x61 patch: two conv + two FC) classifies soil/crop/weed.
Every FC layer is a convolution whose kernel covers the remaining feature map, so one
forward pass over a whole image classifies every patch in it at once:

* ``grid(x)``  — the native strides: one prediction every ``stride`` pixels.
* ``dense(x)`` — the same weights with each pooling stride turned into a dilation of the
  layers after it ("a trous"): one prediction per pixel.
* ``patch(x)`` — the classic N x C x P x P patch input, N x classes output.

All three give the same numbers at the same patch centres (tests check this).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class Pool:
    """Max pooling layer of a patch network."""

    kernel: int
    stride: int


class PatchNet(nn.Module):
    """A patch classifier made of convolutions (FC layers included) and max-pools.

    ``layers`` is a sequence of ``nn.Conv2d``, ``Pool``, ``"relu"`` and ``"lrn"`` items.
    """

    def __init__(self, layers: list, patch: int, n_classes: int) -> None:
        super().__init__()
        self.layers = layers
        self.convs = nn.ModuleList(layer for layer in layers if isinstance(layer, nn.Conv2d))
        self.patch_size = patch
        self.n_classes = n_classes
        self.lrn = nn.LocalResponseNorm(5)
        self.stride = 1
        size = patch
        self.head_start, self.head_size = 0, patch   # the FC part: layers after the last pool
        for i, layer in enumerate(layers):
            if isinstance(layer, nn.Conv2d):
                size -= layer.kernel_size[0] - 1
            elif isinstance(layer, Pool):
                size = (size - layer.kernel) // layer.stride + 1
                self.stride *= layer.stride
                self.head_start, self.head_size = i + 1, size
        if size != 1:
            raise ValueError(f"layers reduce a {patch}x{patch} patch to {size}x{size}, not 1x1")

    def _run(self, x: torch.Tensor, dilate: bool, stop: int | None = None, start: int = 0) -> torch.Tensor:
        dilation = 1
        for layer in self.layers[start:stop]:
            if isinstance(layer, nn.Conv2d):
                x = F.conv2d(x, layer.weight, layer.bias, dilation=dilation)
            elif isinstance(layer, Pool):
                x = F.max_pool2d(x, layer.kernel, stride=1 if dilate else layer.stride, dilation=dilation)
                if dilate:
                    dilation *= layer.stride
            elif layer == "relu":
                x = F.relu(x)
            elif layer == "lrn":
                x = self.lrn(x)
        return x

    def patch(self, x: torch.Tensor) -> torch.Tensor:
        """Logits N x classes of N patches N x C x P x P."""
        if x.shape[-2:] != (self.patch_size, self.patch_size):
            raise ValueError(f"patches must be {self.patch_size}x{self.patch_size}, got {tuple(x.shape[-2:])}")
        return self._run(x, dilate=False)[:, :, 0, 0]

    def grid(self, x: torch.Tensor) -> torch.Tensor:
        """Logits at patch centres every ``stride`` pixels: output (i, j) is the patch at (i*s, j*s)."""
        return self._run(x, dilate=False)

    def dense(self, x: torch.Tensor) -> torch.Tensor:
        """Logits for every patch: output (i, j) is the patch with top-left corner (i, j)."""
        return self._run(x, dilate=True)

    def grid_at(self, x: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
        """Logits N x classes of the ``grid`` cells (rows[k], cols[k]) only: the convolution
        trunk runs on the whole image, the FC head only on the requested cells."""
        trunk = self._run(x, dilate=False, stop=self.head_start)[0]
        k = torch.arange(self.head_size)
        windows = trunk[:, (rows[:, None] + k)[:, :, None], (cols[:, None] + k)[:, None, :]]
        return self._run(windows.permute(1, 0, 2, 3), dilate=False, start=self.head_start)[:, :, 0, 0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Training forward pass on patches (same as ``patch``)."""
        return self.patch(x)


def snet(in_channels: int, width: int = 8) -> PatchNet:
    """sNet: 15x15 patch -> vegetation / not (thesis 2.2.1, Fig. 2.3)."""
    layers = [nn.Conv2d(in_channels, width, 5), "relu", Pool(3, 2), "lrn", nn.Conv2d(width, 2, 5)]
    return PatchNet(layers, patch=15, n_classes=2)


def cnet(in_channels: int, width: int = 16, hidden: int = 48) -> PatchNet:
    """cNet: 61x61 patch -> soil / crop / weed (thesis 2.2.1, Fig. 2.3)."""
    layers = [nn.Conv2d(in_channels, width, 7), "relu", Pool(3, 2),
              nn.Conv2d(width, 2 * width, 5), "relu", Pool(3, 2),
              nn.Conv2d(2 * width, hidden, 11), "relu", nn.Conv2d(hidden, 3, 1)]
    return PatchNet(layers, patch=61, n_classes=3)


def features(net: PatchNet, x: torch.Tensor) -> torch.Tensor:
    """Activations before the classifier layer on the native grid (cNet: the FC1 output), N x D x h x w."""
    return net._run(x, dilate=False, stop=len(net.layers) - 1)
