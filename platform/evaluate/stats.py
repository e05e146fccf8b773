"""Confidence intervals of a success rate (a binomial proportion).

Two intervals, each for its purpose:

- :func:`wald_interval`, the normal approximation ``p +- z sqrt(p (1 - p) / n)``: the paper's
  tables use it (its figures come out exactly: 960/1000 -> 96.0 +- 1.2, 283/300 -> 94.3 +- 2.6,
  2931/3000 -> 97.7 +- 0.5), so our tables in the paper's layout use it too and stay comparable.
  It is unreliable for small n or p near 0 or 1 (at p = 1 its width is 0), so cells with
  ``n * min(p, 1 - p) < 5`` are flagged in the tables.
- :func:`wilson_interval`, the Wilson score interval: keeps its coverage close to nominal for
  small n and extreme p and never leaves [0, 1]; ``results.json`` carries it for every cell and
  the Markdown file prints it below the paper-layout table.
"""

from __future__ import annotations

import math

from scipy import stats as _scipy_stats


def _z(confidence: float) -> float:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    return float(_scipy_stats.norm.ppf(0.5 + confidence / 2))


def _check(successes: int, n: int) -> None:
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got {successes}/{n}")


def wald_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """(rate, half-width) of the normal-approximation interval."""
    _check(successes, n)
    p = successes / n
    return p, _z(confidence) * math.sqrt(p * (1 - p) / n)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """(lower, upper) bound of the Wilson score interval."""
    _check(successes, n)
    z = _z(confidence)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def wald_reliable(successes: int, n: int) -> bool:
    """The usual rule of thumb for the normal approximation: n * min(p, 1 - p) >= 5."""
    return min(successes, n - successes) >= 5


def summarize_rate(successes: int, n: int, confidence: float = 0.95) -> dict[str, float | int | bool]:
    """Every number a results cell needs."""
    rate, half = wald_interval(successes, n, confidence)
    low, high = wilson_interval(successes, n, confidence)
    return {
        "n": n, "successes": successes, "rate": rate, "wald_half_width": half,
        "wilson_low": low, "wilson_high": high, "wald_reliable": wald_reliable(successes, n),
    }  # fmt: skip
