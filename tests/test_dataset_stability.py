"""Generated objects stand: resting upright on the table, the collision form tilts less than
``TILT_LIMIT_DEG`` in 2 s (the env's curriculum starts them upright)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from fcg.config import CoacdConfig, DatasetConfig, RobotConfig, SdfConfig, load_config
from fcg.dataset_tools.bake import bake_dataset
from fcg.dataset_tools.collision import load_collision, to_fixed_vertices
from fcg.dataset_tools.manifest import instance_dirs
from fcg.dataset_tools.stability import TILT_LIMIT_DEG, rest_tilt, tilt_deg

FAST_COACD = CoacdConfig(
    resolution=300, mcts_iterations=10, mcts_nodes=5, mcts_max_depth=1, preprocess_resolution=20
)


def test_tilt_ignores_spin_about_the_vertical():
    start = Rotation.from_euler("x", 90, degrees=True)
    assert tilt_deg(start, Rotation.from_euler("z", 70, degrees=True) * start) == pytest.approx(0, abs=1e-6)
    assert tilt_deg(start, Rotation.from_euler("y", 30, degrees=True) * start) == pytest.approx(30)


def test_a_box_stands_and_a_top_heavy_spike_falls():
    box = to_fixed_vertices(trimesh.creation.box((0.06, 0.06, 0.12)).vertices, 16)[None]
    result = rest_tilt(box, RobotConfig())
    assert result["tilt_deg"] < 1.0 and result["moved_m"] < 0.005
    # an inverted cone on its tip (a few mm of base) cannot stand
    ring = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    top = np.stack([0.05 * np.cos(ring), 0.05 * np.sin(ring), np.full(8, 0.15)], 1)
    tip = np.stack([0.002 * np.cos(ring), 0.002 * np.sin(ring), np.zeros(8)], 1)
    spike = to_fixed_vertices(np.vstack([top, tip]), 16)[None]
    assert rest_tilt(spike, RobotConfig())["tilt_deg"] > 45.0


def _baked(config: DatasetConfig, home) -> list:
    old = os.environ.get("FCG_HOME")
    os.environ["FCG_HOME"] = str(home)  # the CoACD cache lives here
    try:
        summary = bake_dataset(config)
    finally:
        if old is None:
            del os.environ["FCG_HOME"]
        else:
            os.environ["FCG_HOME"] = old
    assert not summary["failed"]
    return instance_dirs(Path(config.root))


def _upright_tilts(folders) -> dict[str, float]:
    robot = RobotConfig()
    return {f.name: rest_tilt(load_collision(f / "collision.npz"), robot)["tilt_deg"] for f in folders}


def test_spray_bottles_stand_upright(tmp_path):
    """The two spray bottles that fell over with farthest-point hull vertices (fast CoACD here)."""
    config = DatasetConfig(
        name="stand", root=str(tmp_path / "stand"), categories=["spray_bottle"], instances_per_category=2,
        train_per_category=1, workers=2, coacd=FAST_COACD, sdf=SdfConfig(resolution=16), mjx_seeds=0,
    )  # fmt: skip
    tilts = _upright_tilts(_baked(config, tmp_path / "home"))
    assert len(tilts) == 2 and max(tilts.values()) < TILT_LIMIT_DEG, tilts


@pytest.mark.slow
def test_default_dataset_stands_upright(tmp_path):
    """Every object of the default dataset (paper preset, its CoACD settings): ~10 min here."""
    config = load_config(preset="paper-explicit").dataset.model_copy(
        update={"root": str(tmp_path / "paper"), "mjx_seeds": 0}  # the hulls, not the grasps
    )
    tilts = _upright_tilts(_baked(config, tmp_path / "home"))
    assert len(tilts) == len(config.categories) * config.instances_per_category
    assert max(tilts.values()) < TILT_LIMIT_DEG, {
        k: round(v, 1) for k, v in tilts.items() if v >= TILT_LIMIT_DEG
    }
