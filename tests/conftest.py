"""Shared test fixtures. Tests write only under tmp_path; JAX runs on the CPU."""

import os

import pytest

import fcg  # noqa: F401  (sets the CPU XLA flag before JAX starts; see platform/__init__.py)

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True, scope="session")
def _shared_jax_cache(tmp_path_factory):
    """One persistent XLA cache for the session (FCG_HOME/jax-cache): tests that compile the same
    update (same toy env and network) load it instead of compiling again."""
    mp = pytest.MonkeyPatch()
    mp.setenv("FCG_HOME", str(tmp_path_factory.mktemp("fcg-home")))
    yield
    mp.undo()
