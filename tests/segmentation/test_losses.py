"""Lovasz-softmax: the exact IoU loss on hard predictions, zero when perfect, and a usable gradient."""

import pytest
import torch

from nodes.segmentation.losses import lovasz_softmax, segmentation_loss


def _one_hot_logits(labels: torch.Tensor, scale: float = 50.0) -> torch.Tensor:
    return torch.nn.functional.one_hot(labels, 3).permute(0, 3, 1, 2).float() * scale


def test_perfect_prediction_has_zero_loss():
    labels = torch.randint(0, 3, (2, 6, 6))
    assert lovasz_softmax(_one_hot_logits(labels), labels).item() == pytest.approx(0.0, abs=1e-6)


def test_hard_predictions_give_one_minus_iou():
    labels = torch.tensor([[[0, 0, 1, 1]]])
    pred = torch.tensor([[[0, 1, 1, 1]]])           # class 0 IoU 1/2, class 1 IoU 2/3
    loss = lovasz_softmax(_one_hot_logits(pred), labels).item()
    assert loss == pytest.approx(((1 - 1 / 2) + (1 - 2 / 3)) / 2, abs=1e-4)


def test_gradient_flows_and_unknown_kind_raises():
    logits = torch.zeros(1, 3, 4, 4, requires_grad=True)
    labels = torch.randint(0, 3, (1, 4, 4))
    segmentation_loss(logits, labels, torch.ones(3), "lovasz").backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="unknown loss"):
        segmentation_loss(logits, labels, torch.ones(3), "dice")


def test_ignored_pixels_count_in_no_loss_term():
    labels = torch.tensor([[[0, 1, 255, 255]]])
    good = torch.nn.functional.one_hot(torch.tensor([[[0, 1, 0, 0]]]), 3).permute(0, 3, 1, 2).float() * 50
    wrong = good.clone()
    wrong[0, :, 0, 2:] = torch.tensor([0.0, 0.0, 50.0])[:, None]   # "wrong" only where ignored
    for kind in ("ce", "lovasz"):
        a = segmentation_loss(good, labels, torch.ones(3), kind)
        b = segmentation_loss(wrong, labels, torch.ones(3), kind)
        assert a.item() == pytest.approx(b.item(), abs=1e-6) and a.item() < 1e-3
