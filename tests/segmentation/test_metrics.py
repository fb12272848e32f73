"""Evaluation metrics on hand-made masks."""

import math

import numpy as np
import pytest

from nodes.segmentation.metrics import average_precision, blob_outcomes, blob_scores, confusion, scores


def test_scores_on_hand_made_masks():
    truth = np.array([[0, 0, 1, 1],
                      [0, 2, 2, 1]])
    pred = np.array([[0, 1, 1, 1],
                     [0, 2, 0, 2]])
    cm = confusion(truth, pred)
    assert cm.tolist() == [[2, 1, 0], [0, 2, 1], [1, 0, 1]]
    s = scores(cm)
    assert s["iou"]["soil"] == pytest.approx(2 / 4)
    assert s["iou"]["crop"] == pytest.approx(2 / 4)
    assert s["iou"]["weed"] == pytest.approx(1 / 3)
    assert s["miou"] == pytest.approx((0.5 + 0.5 + 1 / 3) / 3)
    assert s["global_accuracy"] == pytest.approx(5 / 8)
    assert s["class_accuracy"] == pytest.approx({"soil": 2 / 3, "crop": 2 / 3, "weed": 1 / 2})
    assert s["vegetation_precision"] == pytest.approx(4 / 5)   # predicted veg 5, of which truly veg 4
    assert s["vegetation_recall"] == pytest.approx(4 / 5)      # true veg 5, of which predicted veg 4


def test_perfect_and_absent_classes():
    truth = np.zeros((3, 3), int)
    s = scores(confusion(truth, truth))
    assert s["iou"]["soil"] == 1.0 and math.isnan(s["iou"]["crop"]) and s["miou"] == 1.0


def test_confusion_rejects_bad_input():
    with pytest.raises(ValueError, match="differ in shape"):
        confusion(np.zeros((2, 2), int), np.zeros((2, 3), int))
    with pytest.raises(ValueError, match=r"0\.\.2"):
        confusion(np.zeros((2, 2), int), np.full((2, 2), 3))


def test_average_precision():
    assert average_precision(np.array([1, 0, 1]), np.array([0.9, 0.8, 0.7]), 2) == pytest.approx((1 + 2 / 3) / 2)
    assert average_precision(np.array([1, 1]), np.array([0.1, 0.2]), 4) == pytest.approx(0.5)


def test_blob_scores():
    truth = np.zeros((5, 9), int)
    pred = np.zeros((5, 9), int)
    for rows, cols, true_cls, pred_cls in [(slice(0, 2), slice(0, 2), 1, 1),   # crop blob, right
                                           (slice(3, 5), slice(0, 2), 2, 1),   # weed blob called crop
                                           (slice(0, 2), slice(5, 8), 2, 2)]:  # weed blob, right
        truth[rows, cols] = true_cls
        pred[rows, cols] = pred_cls
    score = np.where(pred > 0, 0.5, 0.0)
    score[0:2, 0:2] = 0.9
    out = blob_outcomes(truth, pred, score)
    assert sorted(out) == sorted([(1, 1, 0.9), (2, 1, 0.5), (2, 2, 0.5)])
    b = blob_scores(out)
    assert b["blob_ma"] == pytest.approx((1.0 + 0.5) / 2)
    assert b["blob_map"] == pytest.approx((1.0 + 0.5) / 2)   # crop AP 1; weed AP: 1 of 2 true weed blobs found
    assert b["blobs"] == 3
