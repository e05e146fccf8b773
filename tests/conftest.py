"""Shared test fixtures. Tests write only under tmp_path; JAX runs on the CPU."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
