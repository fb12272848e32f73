"""Training helpers: the weight average (EMA), the loss class weights, config checks."""

import numpy as np
import pytest
import torch
from torch import nn

from nodes.segmentation.datasets import Sample
from nodes.segmentation.train import TrainConfig, class_weights, ema_update


def _toy() -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(2, 3, 1), nn.BatchNorm2d(3))


def test_ema_update_is_the_weighted_average_of_params_and_buffers():
    torch.manual_seed(0)
    average, model = _toy(), _toy()
    model.train()
    model(torch.randn(4, 2, 5, 5))   # moves the BatchNorm statistics and counter
    before = {k: v.clone() for k, v in average.state_dict().items()}
    ema_update(average, model, 0.9)
    after, target = average.state_dict(), model.state_dict()
    for key, value in after.items():
        if value.dtype.is_floating_point:
            assert torch.allclose(value, 0.9 * before[key] + 0.1 * target[key]), key
        else:
            assert torch.equal(value, target[key]), key   # num_batches_tracked copied
    assert int(after["1.num_batches_tracked"]) == 1
    assert not torch.equal(after["0.weight"], target["0.weight"])


def test_ema_converges_to_a_fixed_model_and_decay_one_minus_is_copy():
    torch.manual_seed(1)
    average, model = _toy(), _toy()
    for _ in range(200):
        ema_update(average, model, 0.95)
    pairs = zip(average.parameters(), model.parameters(), strict=True)
    gap = max(float((a - m).detach().abs().max()) for a, m in pairs)
    assert gap < 1e-3   # 0.95 ** 200 ~ 3.5e-5 of the start left
    other = _toy()
    ema_update(other, model, 1e-9)
    assert all(torch.allclose(a, m) for a, m in zip(other.parameters(), model.parameters(), strict=True))


def test_class_weights_power():
    labels = np.array([[0] * 90 + [1] * 2 + [2] * 8], dtype=np.uint8)
    src = [[Sample("x", np.zeros((1, 100, 2), np.uint8), labels, "rnir")]]
    assert torch.allclose(class_weights(src, power=0.0), torch.ones(3))
    w = class_weights(src, power=0.5)
    freq = np.array([0.9, 0.02, 0.08])
    expect = freq ** -0.5 / (freq ** -0.5).mean()
    assert np.allclose(w.numpy(), expect, rtol=1e-5)
    assert float(w.mean()) == pytest.approx(1.0)
    assert w[1] > w[2] > w[0]


@pytest.mark.parametrize("kwargs, match", [({"ema": 1.0}, "ema"), ({"ema": 0.0}, "ema"),
                                           ({"ema": -0.5}, "ema"), ({"class_power": -0.1}, "class_power"),
                                           ({"class_power": 2.0}, "class_power"), ({"focus": 1.5}, "focus"),
                                           ({"depth": 0}, "depth")])
def test_config_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**kwargs)
