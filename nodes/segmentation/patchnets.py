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
            elif i == self.head_start and layer in ("relu", "lrn"):
                self.head_start = i + 1   # pointwise layers right after the last pool belong to the trunk
        if size != 1:
            raise ValueError(f"layers reduce a {patch}x{patch} patch to {size}x{size}, not 1x1")

    def _run(self, x: torch.Tensor, dilate: bool, stop: int | None = None, start: int = 0) -> torch.Tensor:
        dilation = 1
        for layer in self.layers[start:stop]:
            if isinstance(layer, nn.Conv2d):
                x = F.conv2d(x, layer.weight, layer.bias, dilation=dilation)
            elif isinstance(layer, Pool):
                x = max_pool(x, layer.kernel, stride=1 if dilate else layer.stride, dilation=dilation)
                if dilate:
                    dilation *= layer.stride
            elif layer == "relu":
                x = F.relu(x)
            elif layer == "lrn":
                x = local_response_norm(x)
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
        return self._head_at(self._run(x, dilate=False, stop=self.head_start), rows, cols, 1)

    def dense_at(self, x: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
        """Logits N x classes of the ``dense`` outputs (rows[k], cols[k]) only (dilated trunk
        on the whole image, the FC head only at the requested pixels)."""
        return self._head_at(self._run(x, dilate=True, stop=self.head_start), rows, cols, self.stride)

    def _head_at(self, trunk: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, step: int) -> torch.Tensor:
        """The FC head at trunk windows with top-left (rows, cols) and tap spacing ``step``: its
        first layer (a convolution covering the window) as one gather + matrix product."""
        conv = self.layers[self.head_start]
        channels, height, width = trunk.shape[1:]
        k = torch.arange(self.head_size) * step
        index = (rows[:, None, None] + k[:, None]) * width + cols[:, None, None] + k[None, :]  # N x kh x kw
        pixels = trunk[0].reshape(channels, height * width).T.contiguous()            # HW x C
        windows = pixels[index.reshape(-1)].reshape(len(rows), -1)                   # N x (kh kw C)
        weight = conv.weight.permute(0, 2, 3, 1).reshape(conv.out_channels, -1)
        out = torch.addmm(conv.bias, windows, weight.T)[:, :, None, None]
        return self._run(out, dilate=False, start=self.head_start + 1)[:, :, 0, 0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Training forward pass on patches (same as ``patch``)."""
        return self.patch(x)


def max_pool(x: torch.Tensor, kernel: int, stride: int, dilation: int = 1) -> torch.Tensor:
    """``F.max_pool2d(x, kernel, stride, dilation=dilation)`` (no padding) as separable shifted
    maxima: the same numbers, ~15x faster for stride 1 on CPU."""
    span = (kernel - 1) * dilation
    height, width = x.shape[-2] - span, x.shape[-1] - span
    rows = x[..., :height, :]
    for i in range(1, kernel):
        rows = torch.maximum(rows, x[..., i * dilation:i * dilation + height, :])
    out = rows[..., :width]
    for i in range(1, kernel):
        out = torch.maximum(out, rows[..., i * dilation:i * dilation + width])
    return out[..., ::stride, ::stride] if stride > 1 else out


def local_response_norm(x: torch.Tensor, size: int = 5, alpha: float = 1e-4, beta: float = 0.75,
                        k: float = 1.0) -> torch.Tensor:
    """Cross-channel LRN, ``x / (k + alpha/size * sum of x^2 over size channels)^beta`` as
    ``F.local_response_norm`` defines it, with shifted sums instead of a 3-D average pool."""
    n = x.shape[1]
    sq = F.pad(x * x, (0, 0, 0, 0, size // 2, (size - 1) // 2))
    total = sq[:, :n].clone()
    for i in range(1, size):
        total += sq[:, i:i + n]
    return x / total.mul_(alpha / size).add_(k).pow_(beta)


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
