"""Pixel-wise crop/weed network: a small U-Net-like encoder-decoder (thesis 2.3.2, Basic SegNet's role).

The encoder-decoder runs at a reduced internal resolution (``1/factor`` of the image, as
the thesis downscales its inputs); its logits are upsampled to the output resolution
(``1/out_stride`` of the image) and refined there by a pointwise head that sees the raw
bands, so plant borders stay sharp at a small cost.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


class PixelNet(nn.Module):
    """U-Net-like soil/crop/weed segmenter for ``in_channels`` bands scaled to [0, 1]."""

    def __init__(self, in_channels: int, width: int = 16, depth: int = 3, factor: int = 4,
                 out_stride: int = 2) -> None:
        super().__init__()
        if factor % out_stride:
            raise ValueError(f"factor {factor} must be a multiple of out_stride {out_stride}")
        self.in_channels, self.width, self.depth = in_channels, width, depth
        self.factor, self.out_stride = factor, out_stride
        widths = [width * 2**i for i in range(depth + 1)]
        self.down = nn.ModuleList([_block(in_channels, widths[0])] +
                                  [_block(widths[i], widths[i + 1]) for i in range(depth)])
        self.up = nn.ModuleList(nn.ConvTranspose2d(widths[i + 1], widths[i], 2, stride=2) for i in range(depth))
        self.merge = nn.ModuleList(_block(2 * widths[i], widths[i]) for i in range(depth))
        self.classify = nn.Conv2d(widths[0], 3, 1)
        self.refine = nn.Sequential(nn.Conv2d(3 + in_channels, 16, 1), nn.ReLU(inplace=True), nn.Conv2d(16, 3, 1))

    @property
    def multiple(self) -> int:
        """Input sizes are padded to a multiple of this."""
        return self.factor * 2**self.depth

    def config(self) -> dict:
        """Constructor arguments (stored with the weights)."""
        return {"in_channels": self.in_channels, "width": self.width, "depth": self.depth,
                "factor": self.factor, "out_stride": self.out_stride}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits N x 3 x ceil(H/s) x ceil(W/s) (s = ``out_stride``) for N x C x H x W inputs."""
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"PixelNet expects N x {self.in_channels} x H x W, got {tuple(x.shape)}")
        height, width = x.shape[-2:]
        m = self.multiple
        pad_h, pad_w = (-height) % m, (-width) % m
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
        out = F.avg_pool2d(x, self.out_stride) if self.out_stride > 1 else x
        logits = self.forward_pooled(out)
        s = self.out_stride
        return logits[..., : -(-height // s), : -(-width // s)]

    def forward_pooled(self, out: torch.Tensor) -> torch.Tensor:
        """Logits for an input already average-pooled by ``out_stride`` (sides multiples of
        ``multiple / out_stride``); training runs on such pre-pooled images."""
        step = self.factor // self.out_stride
        h = F.avg_pool2d(out, step) if step > 1 else out
        skips = []
        for i, block in enumerate(self.down):
            h = block(h if i == 0 else F.max_pool2d(h, 2))
            skips.append(h)
        for i in reversed(range(self.depth)):
            h = self.merge[i](torch.cat([self.up[i](h), skips[i]], dim=1))
        coarse = self.classify(h)
        if step > 1:
            coarse = F.interpolate(coarse, scale_factor=step, mode="bilinear", align_corners=False)
        return coarse + self.refine(torch.cat([coarse, out], dim=1))
