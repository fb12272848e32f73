"""Summarization objective: monotone submodular coverage, lazy greedy on toy cases."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nodes.segmentation.summarize import coverage, histograms, idf_similarity, lazy_greedy


def _random_sim(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = rng.random((n, 5))
    return idf_similarity(v * (v > 0.4))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_coverage_is_monotone_submodular(seed):
    sim = _random_sim(seed, 7)
    rng = np.random.default_rng(seed)
    b = sorted(rng.choice(7, size=4, replace=False).tolist())
    a = b[:2]
    for x in set(range(7)) - set(b):
        gain_a = coverage(sim, [*a, x]) - coverage(sim, a)
        gain_b = coverage(sim, [*b, x]) - coverage(sim, b)
        assert gain_a >= gain_b - 1e-9           # diminishing returns
        assert gain_b >= -1e-12                  # monotone


def test_greedy_finds_known_optimum_on_clusters():
    # three tight clusters of sizes 4, 3, 2 (similar inside, dissimilar across): the best
    # 3-summary takes one image per cluster, and the cluster centres cover best
    sim = np.full((9, 9), 0.05)
    groups = [[0, 1, 2, 3], [4, 5, 6], [7, 8]]
    for g in groups:
        for i, j in itertools.product(g, g):
            sim[i, j] = 0.8
    sim[0, 0:4] = sim[0:4, 0] = 0.9          # image 0 is the centre of cluster 1
    np.fill_diagonal(sim, 1.0)
    chosen = lazy_greedy(sim, 3)
    assert chosen[0] == 0
    assert sorted(next(i for i, g in enumerate(groups) if c in g) for c in chosen) == [0, 1, 2]
    best = max(itertools.combinations(range(9), 3), key=lambda s: coverage(sim, list(s)))
    assert coverage(sim, chosen) == pytest.approx(coverage(sim, list(best)))


@pytest.mark.parametrize("seed", range(5))
def test_lazy_greedy_equals_plain_greedy(seed):
    sim = _random_sim(seed, 12)
    chosen: list[int] = []
    for _ in range(5):
        gains = [coverage(sim, [*chosen, j]) if j not in chosen else -1 for j in range(12)]
        chosen.append(int(np.argmax(gains)))
    lazy = lazy_greedy(sim, 5)
    for k in range(1, 6):                        # same objective after every step (ties may differ)
        assert coverage(sim, lazy[:k]) == pytest.approx(coverage(sim, chosen[:k]))


def test_idf_similarity_and_histograms():
    hist = histograms([np.array([[0.0, 0.0], [0.1, 0.0]]), np.array([[5.0, 5.0]]), np.zeros((0, 2))],
                      np.array([[0.0, 0.0], [5.0, 5.0]]))
    assert hist.tolist() == [[2, 0], [0, 1], [0, 0]]
    sim = idf_similarity(hist)
    assert sim[0, 0] == pytest.approx(1.0) and sim[0, 1] == 0.0 and sim[2].max() == 0.0


def test_k_out_of_range():
    with pytest.raises(ValueError, match="k must be"):
        lazy_greedy(np.eye(3), 4)
