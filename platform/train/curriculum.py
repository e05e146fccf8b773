"""Curriculum scheduler: advance a stage once every object instance (or a given fraction of them)
succeeds often enough.

The statistic of an instance is its success rate over its most recent episodes: the newest
per-update counts are summed until they cover at least ``window_episodes`` episodes (whole
updates, so the window may hold a few more). A stage is passed when every instance has at least
``min_episodes_per_instance`` episodes in its window and, for at least ``advance_instances`` of
the instances (paper: all), a rate >= ``advance_success`` (paper: 50 % for each object); the
instances still below at an advance are kept in ``advanced_without``. The window restarts after
each advance, so the next stage is judged on its own episodes. The whole scheduler state (stage
and windows) goes into the checkpoint, so a resumed run advances exactly when the uninterrupted
one would on the same episodes.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from fcg.config import CurriculumConfig


class CurriculumScheduler:
    def __init__(self, config: CurriculumConfig, num_instances: int):
        self.config = config
        self.num_instances = num_instances
        self.num_stages = len(config.stages)
        # without a curriculum, training runs at full difficulty from the start (the paper's ablation)
        self.stage = 0 if config.enabled else self.num_stages - 1
        self._windows: list[deque[tuple[int, int]]] = [deque() for _ in range(num_instances)]
        self.advanced_without: list[int] = []  # instances below the threshold at the last advance

    @property
    def stage_config(self):
        return self.config.stages[self.stage]

    @property
    def is_last(self) -> bool:
        return self.stage >= self.num_stages - 1

    def window_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """(episodes, successes) per instance in the current windows."""
        episodes = np.array([sum(e for e, _ in w) for w in self._windows], dtype=np.int64)
        successes = np.array([sum(s for _, s in w) for w in self._windows], dtype=np.int64)
        return episodes, successes

    def window_success(self) -> np.ndarray:
        """Success rate per instance (NaN where no episode ended yet)."""
        episodes, successes = self.window_counts()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(episodes > 0, successes / np.maximum(episodes, 1), np.nan)

    def below(self) -> np.ndarray:
        """Indices of the instances whose window rate is under the stage's ``advance_success``."""
        return self._below(*self.window_counts())

    def _below(self, episodes: np.ndarray, successes: np.ndarray) -> np.ndarray:
        return np.flatnonzero(successes < self.stage_config.advance_success * episodes)

    def ready(self) -> bool:
        """Would the current stage be passed on the current windows?"""
        if self.is_last or not self.config.enabled:
            return False
        episodes, successes = self.window_counts()
        stage = self.stage_config
        if np.any(episodes < stage.min_episodes_per_instance):
            return False
        passing = self.num_instances - len(self._below(episodes, successes))
        return passing >= math.ceil(stage.advance_instances * self.num_instances - 1e-9)

    def record(self, episodes: np.ndarray, successes: np.ndarray) -> bool:
        """Add one update's per-instance episode and success counts; True if the stage advanced."""
        episodes = np.asarray(episodes).round().astype(np.int64)
        successes = np.asarray(successes).round().astype(np.int64)
        if episodes.shape != (self.num_instances,) or successes.shape != (self.num_instances,):
            raise ValueError(f"expected counts for {self.num_instances} instances, got {episodes.shape}")
        limit = self.config.window_episodes
        for window, e, s in zip(self._windows, episodes, successes, strict=True):
            if e == 0:
                continue
            window.append((int(e), int(s)))
            while len(window) > 1 and sum(x for x, _ in window) - window[0][0] >= limit:
                window.popleft()
        if self.ready():
            self.advanced_without = [int(i) for i in self.below()]
            self.stage += 1
            self._windows = [deque() for _ in range(self.num_instances)]
            return True
        return False

    def state_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "windows": [[list(x) for x in w] for w in self._windows]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        stage = int(state["stage"])
        if not 0 <= stage < self.num_stages:
            raise ValueError(f"stage {stage} outside the {self.num_stages} configured stages")
        if len(state["windows"]) != self.num_instances:
            raise ValueError(f"windows for {len(state['windows'])} instances, env has {self.num_instances}")
        self.stage = stage
        self._windows = [deque((int(e), int(s)) for e, s in w) for w in state["windows"]]
