"""Compare runs: chosen metrics against env steps and wall-clock, groups as mean with a 95 % band.

Runs that share a ``group`` (seeds of one variant) are resampled onto a common step grid and
drawn as their mean with a Student-t 95 % confidence band, as in the paper's figures; ungrouped
runs are drawn as single lines. ``smooth`` > 1 draws each run's trailing mean over that many
logged rows (the raw rows of an ungrouped run stay, faint): a run whose envs all began their
first episode at once logs a saw-tooth with the episode's period that hides the trend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcg.runs.metrics import series
from fcg.runs.registry import Run


def mean_confidence_interval(samples, confidence: float = 0.95, axis: int = 0):
    """Mean and half-width of the two-sided Student-t interval along ``axis`` (n-1 dof).

    With one sample the half-width is NaN (no spread can be estimated).
    """
    from scipy import stats

    x = np.asarray(samples, dtype=np.float64)
    n = x.shape[axis]
    mean = x.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan)
    sem = x.std(axis=axis, ddof=1) / math.sqrt(n)
    return mean, sem * stats.t.ppf(0.5 + confidence / 2, n - 1)


def trailing_mean(values, window: int) -> np.ndarray:
    """Mean of each value and the ``window - 1`` before it (fewer at the start); NaNs count as
    missing, a window of only NaNs gives NaN."""
    x = np.asarray(values, dtype=np.float64)
    if window < 1:
        raise ValueError(f"smoothing window must be >= 1, got {window}")
    finite = np.isfinite(x)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])  # sums[i]: of the first i
    counts = np.concatenate([[0], np.cumsum(finite)])
    end = np.arange(1, len(x) + 1)
    start = np.maximum(end - window, 0)
    n = counts[end] - counts[start]
    return np.where(n > 0, (sums[end] - sums[start]) / np.maximum(n, 1), np.nan)


@dataclass
class Curve:
    label: str
    steps: np.ndarray
    wall: np.ndarray
    mean: np.ndarray
    half_width: np.ndarray | None  # None for a single run
    n_runs: int
    index: int  # the group's place among all the compared groups: its colour in every panel
    raw: np.ndarray | None = None  # a single run's unsmoothed values where ``mean`` is smoothed


def _group_curves(runs: list[Run], metric: str, points: int = 200, smooth: int = 1) -> list[Curve]:
    groups: dict[str, list[tuple[Run, dict]]] = {}
    for run in runs:
        meta = run.meta()
        label = meta.get("group") or f"{meta.get('name')} ({run.id[-4:]})"
        groups.setdefault(label, []).append((run, meta))
    curves = []
    for index, (label, members) in enumerate(groups.items()):
        data = []
        for run, _ in members:
            steps, walls, values = series(run.metrics(), metric)
            if steps:
                data.append((np.asarray(steps, float), np.asarray(walls, float), np.asarray(values, float)))
        if not data:
            continue
        raw = data[0][2] if len(data) == 1 and smooth > 1 else None
        data = [(s, w, trailing_mean(v, smooth)) for s, w, v in data]
        if len(data) == 1:
            s, w, v = data[0]
            curves.append(Curve(label, s, w, v, None, 1, index, raw))
            continue
        end = min(d[0][-1] for d in data)
        start = max(d[0][0] for d in data)
        grid = np.linspace(start, end, points) if end > start else np.array([end])
        vals = np.stack([np.interp(grid, s, v) for s, _, v in data])
        walls = np.stack([np.interp(grid, s, w) for s, w, _ in data])
        mean, half = mean_confidence_interval(vals)
        curves.append(Curve(label, grid, walls.mean(axis=0), mean, half, len(data), index))
    return curves


def final_values(runs: list[Run], metrics: list[str]) -> list[dict]:
    """One row per run: id, name, group, last step, last value of each metric."""
    rows = []
    for run in runs:
        meta = run.meta()
        records = run.metrics()
        row = {"id": run.id, "name": meta.get("name"), "group": meta.get("group"), "step": None}
        for metric in metrics:
            steps, _, values = series(records, metric)
            row[metric] = values[-1] if values else None
            if steps:
                row["step"] = max(row["step"] or 0, steps[-1])
        rows.append(row)
    return rows


def _short_count(value: float) -> str:
    """An env-step count as a tick label: 0, 500, 20k, 1.5M, 2G."""
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(value) >= scale:
            return f"{value / scale:g}{suffix}"
    return f"{value:g}"


def plot_comparison(
    runs: list[Run], metrics: list[str], out: str | Path, title: str | None = None, smooth: int = 1
) -> Path:
    """Write a PNG: one row per metric, columns = against env steps and against wall-clock;
    ``smooth``: each run's trailing mean over that many logged rows (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    out = Path(out)
    fig, axes = plt.subplots(len(metrics), 2, figsize=(11, 3.2 * len(metrics)), squeeze=False)
    any_data = False
    for row, metric in enumerate(metrics):
        curves = _group_curves(runs, metric, smooth=smooth)
        for col, use_wall in enumerate((False, True)):
            ax = axes[row][col]
            for curve in curves:
                color = f"C{curve.index % 10}"  # a run without this metric keeps the others' colours
                x = curve.wall / 60.0 if use_wall else curve.steps
                label = curve.label + (f" (n={curve.n_runs})" if curve.n_runs > 1 else "")
                if curve.raw is not None:
                    ax.plot(x, curve.raw, color=color, lw=0.8, alpha=0.25)
                ax.plot(x, curve.mean, color=color, label=label, lw=1.6)
                if curve.half_width is not None:
                    ax.fill_between(x, curve.mean - curve.half_width, curve.mean + curve.half_width,
                                    color=color, alpha=0.2, lw=0)  # fmt: skip
                any_data = True
            ax.set_xlabel("wall-clock [min]" if use_wall else "env steps")
            if not use_wall:  # 1.2M, not 1200000 (overlapping tick labels) or matplotlib's 1e6 offset
                ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: _short_count(v)))
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
            if curves and col == 0:
                ax.legend(fontsize=8)
    if not any_data:
        plt.close(fig)
        from fcg.errors import RunError

        raise RunError(f"none of the runs logged any of: {', '.join(metrics)}")
    default = "run comparison (bands: 95 % CI over runs of a group)" if len(runs) > 1 else "learning curves"
    default += f", trailing mean over {smooth} logged rows" if smooth > 1 else ""
    fig.suptitle(title or default)
    fig.tight_layout()
    from fcg.utils.atomic import atomic_open

    with atomic_open(out, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)
    plt.close(fig)
    return out
