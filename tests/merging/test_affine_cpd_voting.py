import numpy as np
import pytest

from nodes.merging.affine import apply, fit_affine, planar, polar_2d, registration_errors
from nodes.merging.cpd import cpd_affine
from nodes.merging.voting import vote_flow


def test_affine_fit_is_exact_on_noiseless_correspondences():
    rng = np.random.default_rng(0)
    src = rng.uniform(-2, 2, (50, 3))
    truth = planar(1.5, -3.0, 0.17, 1.3, 0.85) @ planar(0, 0, -0.4)
    truth[2, :] = [0.01, -0.02, 1.0, 0.3]
    np.testing.assert_allclose(fit_affine(src, apply(truth, src)), truth, atol=1e-12)


def test_affine_fit_refuses_degenerate_input():
    line = np.column_stack([np.arange(5.0), np.arange(5.0), np.zeros(5)])
    with pytest.raises(ValueError, match="collinear"):
        fit_affine(line, line)
    with pytest.raises(ValueError, match="at least 3"):
        fit_affine(line[:2], line[:2])


def test_polar_decomposition_recovers_yaw_and_scales():
    yaw, scales = polar_2d(planar(0, 0, 0.2, 1.3, 0.9)[:2, :2])
    assert yaw == pytest.approx(0.2) and sorted(scales) == pytest.approx([0.9, 1.3])


def test_registration_errors_measure_at_the_centroid():
    truth = planar(10, 0, 0.1)
    est = planar(10.04, 0.0, 0.1)
    e = registration_errors(est, truth, centre=np.array([0.0, 0.0]))
    assert e["translation_m"] == pytest.approx(0.04) and e["rotation_rad"] == pytest.approx(0, abs=1e-12)
    e = registration_errors(planar(10, 0, 0.15, 1.02, 1.0), truth, centre=np.array([0.0, 0.0]))
    assert e["rotation_rad"] == pytest.approx(0.05) and e["scale"] == pytest.approx(0.02)


def test_cpd_recovers_a_known_affine_with_outliers_and_noise():
    rng = np.random.default_rng(3)
    moving = rng.uniform(-1, 1, (400, 3)) * [1, 1, 0.1]
    truth = planar(0.08, -0.05, 0.08, 1.07, 0.95)
    fixed = apply(truth, moving) + rng.normal(0, 0.003, moving.shape)
    fixed = np.vstack([fixed, rng.uniform(-1.2, 1.2, (60, 3)) * [1, 1, 0.1]])
    result = cpd_affine(fixed, moving, init=np.eye(4))
    errors = registration_errors(result.matrix, truth, centre=np.zeros(2))
    assert errors["translation_m"] < 0.005 and errors["rotation_rad"] < 0.005 and errors["scale"] < 0.005
    assert result.sigma2 < 1e-3


def test_cpd_refuses_tiny_clouds():
    with pytest.raises(ValueError, match="at least 3"):
        cpd_affine(np.zeros((2, 3)), np.zeros((10, 3)))


def test_voting_keeps_the_largest_coherent_set():
    rng = np.random.default_rng(0)
    good = np.array([2.0, -1.0]) + rng.normal(0, 0.03, (300, 2))
    bad = rng.uniform(-5, 5, (200, 2))
    mask = vote_flow(np.vstack([good, bad]), step=0.25)
    assert mask[:300].mean() > 0.99
    assert mask[300:].mean() < 0.05


def test_voting_rejects_bad_arguments():
    with pytest.raises(ValueError, match="positive"):
        vote_flow(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        vote_flow(np.zeros((3, 3)), 0.1)
    assert vote_flow(np.zeros((0, 2)), 0.1).shape == (0,)


def test_cpd_says_when_the_clouds_are_out_of_reach():
    rng = np.random.default_rng(1)
    fixed = rng.uniform(0, 1, (200, 3))
    with pytest.raises(ValueError, match="do not overlap"):
        cpd_affine(fixed, fixed + np.array([50.0, 0.0, 0.0]), sigma2=0.05 ** 2)
