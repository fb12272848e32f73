"""Shared fixtures of the fusion tests: the real-data folder and a short simulated recording."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def data_root() -> Path:
    """../shared/data relative to the repository root, or $AGRIGRAPH_DATA."""
    env = os.environ.get("AGRIGRAPH_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "data"


@pytest.fixture(scope="session")
def bonirob_dir() -> Path:
    root = data_root() / "sugarbeets2016_slice"
    if not (root / "calibration").is_dir():
        pytest.skip(f"Sugar Beets 2016 slice not found at {root} (set AGRIGRAPH_DATA)")
    return root


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 s of pattern A with RTK, written by the UGV simulator (no LiDAR, no camera)."""
    from nodes.sim.ugv_sim import UgvSimConfig, write_recording

    path = tmp_path_factory.mktemp("fusion") / "a_rtk_40s.mcap"
    write_recording(UgvSimConfig(pattern="A", gps="rtk", lidar=False, seed=5, duration_s=40.0), path,
                    progress_bar=False)
    return path
