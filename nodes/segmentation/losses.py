"""Training losses of the pixel-wise network: weighted cross entropy and the Lovasz-softmax IoU surrogate."""

from __future__ import annotations

import torch
from torch.nn import functional as F

LOSSES = ("ce", "lovasz")
IGNORE = 255  # label of pixels that no loss term sees


def lovasz_grad(errors_sorted_truth: torch.Tensor) -> torch.Tensor:
    """Gradient of the Lovasz extension of the Jaccard loss for ground truth sorted by decreasing error."""
    gts = errors_sorted_truth.sum()
    intersection = gts - errors_sorted_truth.cumsum(0)
    union = gts + (1.0 - errors_sorted_truth).cumsum(0)
    jaccard = 1.0 - intersection / union
    if jaccard.numel() > 1:
        jaccard[1:] = jaccard[1:] - jaccard[:-1]
    return jaccard


def lovasz_softmax(logits: torch.Tensor, labels: torch.Tensor, ignore: int = IGNORE) -> torch.Tensor:
    """Mean over the classes present in the batch of the Lovasz extension of 1 - IoU
    (Berman et al. 2018) for N x K x H x W logits and N x H x W labels (``ignore`` left out)."""
    probs = torch.softmax(logits, dim=1).permute(0, 2, 3, 1).reshape(-1, logits.shape[1])
    flat = labels.reshape(-1)
    keep = flat != ignore
    probs, flat = probs[keep], flat[keep]
    losses = []
    for c in range(logits.shape[1]):
        truth = (flat == c).float()
        if truth.sum() == 0:
            continue
        errors = (truth - probs[:, c]).abs()
        errors_sorted, order = torch.sort(errors, descending=True)
        losses.append(torch.dot(errors_sorted, lovasz_grad(truth[order])))
    if not losses:
        return logits.sum() * 0.0
    return torch.stack(losses).mean()


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor, weight: torch.Tensor, kind: str) -> torch.Tensor:
    """``ce``: class-weighted cross entropy; ``lovasz``: that plus the Lovasz-softmax term
    (pixels labelled ``IGNORE`` count in neither)."""
    ce = F.cross_entropy(logits, labels, weight=weight, ignore_index=IGNORE)
    if kind == "ce":
        return ce
    if kind == "lovasz":
        return ce + lovasz_softmax(logits, labels)
    raise ValueError(f"unknown loss {kind!r}; expected 'ce' or 'lovasz'")
