import numpy as np
from scipy import ndimage

from nodes.merging.descriptors import daisy, fpfh_height


def _texture(shape=(60, 60), seed=0):
    rng = np.random.default_rng(seed)
    return ndimage.gaussian_filter(rng.normal(size=shape), 2.0)


def test_daisy_has_unit_norm_and_documented_size():
    d = daisy(_texture())
    assert d.shape == (60, 60, 8 * (1 + 2 * 8))
    np.testing.assert_allclose(np.linalg.norm(d[10:-10, 10:-10], axis=-1), 1.0, rtol=1e-5)


def test_daisy_is_invariant_to_gain_and_offset():
    img = _texture()
    np.testing.assert_allclose(daisy(img), daisy(3.0 * img + 0.5), atol=1e-5)


def test_daisy_moves_with_the_image():
    img = _texture((80, 80))
    shifted = np.roll(img, (5, -7), axis=(0, 1))
    a, b = daisy(img), daisy(shifted)
    np.testing.assert_allclose(a[20:60, 20:60], b[25:65, 13:53], atol=1e-4)


def test_daisy_tells_different_places_apart():
    d = daisy(_texture((80, 80)))
    same = np.linalg.norm(d[40, 40] - d[40, 40])
    other = np.linalg.norm(d[40, 40] - d[20, 60])
    assert same == 0 and other > 0.3


def _surface(shape=(50, 50), seed=1):
    return 0.05 * _texture(shape, seed) / _texture(shape, seed).std()


def test_fpfh_is_invariant_to_height_offset_and_to_rotation():
    h = _surface()
    valid = np.ones(h.shape, bool)
    a = fpfh_height(h, valid, cell=0.04)
    b = fpfh_height(h + 1.7, valid, cell=0.04)
    np.testing.assert_allclose(a, b, atol=1e-4)
    r = fpfh_height(np.rot90(h), valid, cell=0.04)  # r[i, j] describes h at (j, W-1-i)
    back = np.rot90(r, k=-1)
    inner = (slice(8, -8), slice(8, -8))
    assert np.median(np.linalg.norm(a[inner] - back[inner], axis=-1)) < 0.05
    assert np.median(np.linalg.norm(a[inner] - a[inner][::-1, ::-1], axis=-1)) > 0.2


def test_fpfh_is_zero_on_invalid_cells():
    h = _surface()
    valid = np.ones(h.shape, bool)
    valid[:, :10] = False
    f = fpfh_height(h, valid, cell=0.04)
    assert np.all(f[:, :10] == 0) and np.all(np.linalg.norm(f[:, 20:], axis=-1) > 0.99)
