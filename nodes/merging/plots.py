"""Success-rate curves of an `eval registration` result (like thesis Fig. 4.4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

AXES = (("dt_m", "initial translation error [m]"), ("dyaw_rad", "initial heading error [rad]"),
        ("scale_err", "directional scale error"))


def marginal(conditions: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    """Success rate per value of ``key``, averaged over the other two error axes."""
    values = sorted({c[key] for c in conditions})
    rates = [np.mean([c["rate"] for c in conditions if c[key] == v]) for v in values]
    return np.array(values), np.array(rates)


def plot_result(result: dict, path: str | Path) -> None:
    """Write a PNG: one panel per error axis, one curve per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = {"agricolmap": result, **result.get("baselines", {})}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, (key, label) in zip(axes, AXES, strict=True):
        for name, r in methods.items():
            x, y = marginal(r["success_by_condition"], key)
            ax.plot(x, y, marker="o", lw=2.5 if name == "agricolmap" else 1.2, label=name)
        ax.set_xlabel(label)
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate")
    axes[-1].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"UGV->UAV registration, {result.get('crop', '?')} layout, {result['trials']} trials")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
