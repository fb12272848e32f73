"""NDVI and the NDVI vegetation mask."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nodes.segmentation.vegetation import ndvi, vegetation_mask


def test_ndvi_known_values():
    red = np.array([[10, 200, 0, 50]], np.uint8)
    nir = np.array([[90, 100, 0, 50]], np.uint8)
    np.testing.assert_allclose(ndvi(red, nir), [[0.8, -1 / 3, 0.0, 0.0]], rtol=1e-6)


def test_mask_threshold_and_nan():
    red = np.array([10.0, 10.0, np.nan, 45.0])
    nir = np.array([90.0, 10.5, 50.0, 55.0])
    np.testing.assert_array_equal(vegetation_mask(red, nir, 0.05), [True, False, False, True])


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="differ in shape"):
        ndvi(np.zeros((2, 2)), np.zeros((2, 3)))


@given(arrays(np.uint8, (4, 5)), arrays(np.uint8, (4, 5)))
def test_ndvi_is_bounded(red, nir):
    v = ndvi(red, nir)
    assert v.dtype == np.float32
    assert np.all((v >= -1) & (v <= 1))


@given(st.floats(-1, 1))
def test_mask_monotone_in_threshold(t):
    rng = np.random.default_rng(0)
    red, nir = rng.integers(0, 255, (2, 8, 8))
    assert vegetation_mask(red, nir, t).sum() >= vegetation_mask(red, nir, min(t + 0.1, 1.0)).sum()
