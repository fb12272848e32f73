"""sNet/cNet: shapes, and dense / grid (fully convolutional) outputs equal to patch-wise ones."""

import pytest
import torch

from nodes.segmentation.patchnets import cnet, features, local_response_norm, max_pool, snet


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.mark.parametrize(("make", "patch", "classes", "stride"), [(snet, 15, 2, 2), (cnet, 61, 3, 4)])
def test_shapes(make, patch, classes, stride):
    net = make(4)
    assert net.patch_size == patch and net.stride == stride
    assert net.patch(torch.rand(5, 4, patch, patch)).shape == (5, classes)
    x = torch.rand(1, 4, patch + 40, patch + 21)
    assert net.dense(x).shape == (1, classes, 41, 22)
    assert net.grid(x).shape == (1, classes, 40 // stride + 1, 21 // stride + 1)


@pytest.mark.parametrize("make", [snet, cnet])
def test_dense_and_grid_equal_patchwise(make):
    net = make(2).eval()
    p, s = net.patch_size, net.stride
    x = torch.rand(1, 2, p + 3 * s + 1, p + 5 * s + 2)
    with torch.no_grad():
        dense, grid = net.dense(x), net.grid(x)
        for i, j in [(0, 0), (3, 1), (1, 5), (2, 3)]:
            y0, x0 = i * s, j * s
            ref = net.patch(x[:, :, y0:y0 + p, x0:x0 + p])[0]
            torch.testing.assert_close(grid[0, :, i, j], ref, atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(dense[0, :, y0, x0], ref, atol=1e-5, rtol=1e-4)
        # an off-grid pixel: only the dense form has it
        ref = net.patch(x[:, :, 1:1 + p, 3:3 + p])[0]
        torch.testing.assert_close(dense[0, :, 1, 3], ref, atol=1e-5, rtol=1e-4)


def test_wrong_patch_size_raises():
    with pytest.raises(ValueError, match="61x61"):
        cnet(2).patch(torch.rand(1, 2, 60, 60))


def test_cnet_features_are_fc1():
    net = cnet(2)
    f = features(net, torch.rand(1, 2, 61 + 8, 61))
    assert f.shape == (1, 48, 3, 1)


@pytest.mark.parametrize(("kernel", "stride", "dilation"), [(3, 1, 1), (3, 2, 1), (3, 1, 2), (3, 2, 2), (2, 2, 1)])
def test_max_pool_equals_torch(kernel, stride, dilation):
    x = torch.randn(2, 5, 23, 19)
    ref = torch.nn.functional.max_pool2d(x, kernel, stride, dilation=dilation)
    out = max_pool(x, kernel, stride, dilation)
    assert out.shape == ref.shape
    torch.testing.assert_close(out, ref, atol=0, rtol=0)


def test_local_response_norm_equals_torch():
    x = torch.randn(2, 8, 7, 9) * 30
    torch.testing.assert_close(local_response_norm(x), torch.nn.functional.local_response_norm(x, 5))


@pytest.mark.parametrize("make", [snet, cnet])
def test_dense_at_equals_dense(make):
    net = make(2).eval()
    p = net.patch_size
    x = torch.rand(1, 2, p + 13, p + 17)
    rows, cols = torch.tensor([0, 13, 5, 7]), torch.tensor([0, 17, 2, 11])
    with torch.no_grad():
        dense = net.dense(x)[0]
        torch.testing.assert_close(net.dense_at(x, rows, cols), dense[:, rows, cols].T, atol=1e-5, rtol=1e-4)
