"""Shared test fixtures. Tests write only under tmp_path; JAX runs on the CPU."""

import ctypes.util
import os

import pytest

import fcg  # noqa: F401  (sets the CPU XLA flag before JAX starts; see platform/__init__.py)

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
if ctypes.util.find_library("OSMesa"):  # make system-deps; mujoco fixes its GL backend at its first import
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


@pytest.fixture(autouse=True, scope="session")
def _shared_jax_cache(tmp_path_factory):
    """One persistent XLA cache for the session (FCG_HOME/jax-cache): tests that compile the same
    update (same toy env and network) load it instead of compiling again."""
    mp = pytest.MonkeyPatch()
    mp.setenv("FCG_HOME", str(tmp_path_factory.mktemp("fcg-home")))
    yield
    mp.undo()


# The smallest bake that still runs the real pipeline: one instance per category (train split).
FAST_BAKE = [
    "dataset.instances_per_category=1",
    "dataset.train_per_category=1",
    "dataset.coacd.resolution=300",
    "dataset.coacd.mcts_iterations=10",
    "dataset.coacd.preprocess_resolution=20",
    "dataset.sdf.resolution=16",
    "dataset.mjx_seeds=0",  # the MJX grip check compiles an env (minutes): tests/test_dataset_mjx_check.py runs it
]


@pytest.fixture(scope="session")
def smoke_dataset(tmp_path_factory):
    """The smoke preset's config over a quickly baked dataset (one instance per category, coarse
    CoACD and SDF) under tmp: what the real MJX env needs, baked once per session."""
    from fcg.config import load_config
    from fcg.dataset_tools.bake import bake_dataset

    root = tmp_path_factory.mktemp("smoke-dataset")
    config = load_config("smoke", [*FAST_BAKE, f"dataset.root={root}"])
    bake_dataset(config.dataset)
    return config
