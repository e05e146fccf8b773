"""What a category builder returns, and the recorded parameter sampler the builders share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from manifold3d import Manifold


@dataclass
class Built:
    """A solid and its functional parts in the builder's own frame (before recentring).

    Points move with the recentring, directions do not, heights are z coordinates.
    """

    solid: Manifold
    points: dict[str, np.ndarray]
    directions: dict[str, np.ndarray]
    heights: dict[str, float] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)


class Sampler:
    """Draws shape parameters from one generator and records every draw under its name."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.params: dict[str, float] = {}

    def uniform(self, name: str, lo: float, hi: float) -> float:
        return self.record(name, self.rng.uniform(lo, hi))

    def choice(self, name: str, options: tuple[float, ...]) -> float:
        return self.record(name, options[int(self.rng.integers(len(options)))])

    def record(self, name: str, value: float) -> float:
        if name in self.params:
            raise KeyError(f"parameter {name!r} drawn twice")
        self.params[name] = float(value)
        return float(value)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)
