"""Evaluation results: ``eval/results.json`` and a Markdown table in the paper's layout.

``results.json``::

    {"run": id, "checkpoint": file name, "env_steps": int, "representation": "explicit",
     "attempts_per_object": 100, "episode_steps": 300, "confidence": 0.95,
     "interval_methods": {"table": "wald", "also": "wilson"},
     "splits": {"train": {"categories": {"drill": cell, ..., "all": cell},
                          "instances": {"drill_00": cell, ...},
                          "pregrasp_rate": float,
                          "by_start": {"upright": {"success": cell, "pregrasp_rate": float}, ...},
                          "closest": {"drill": near, ..., "all": near}},
                "test": {...}}}

where a cell is :func:`fcg.evaluate.stats.summarize_rate`'s dict (n, successes, rate,
wald_half_width, wilson_low, wilson_high, wald_reliable). The Markdown table shows
``mean +- half-width`` in percent per category and for all of them, train and test columns,
as the paper's Tables; a dagger marks cells where the normal approximation is unreliable.
``by_start`` (attempts from a 'full' placement only) splits the attempts by how the object lay at
the start (the env's ``START_SIDES``). ``closest`` (:func:`closest_results`) says how near the
attempts came: per category the median and 10th percentile of each attempt's smallest hand-to-
grasp distance (m) and the median rotation error at that step (rad), and the median and 10th
percentile of each attempt's smallest target gap (:func:`fcg.env.rewards.target_gap`: r_T's pose
conditions in units of their tolerances, below 1 where they hold); None where the env has none.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fcg.evaluate.stats import summarize_rate
from fcg.utils.atomic import write_json, write_text


def split_results(
    attempts: np.ndarray,
    successes: np.ndarray,
    pregrasp: int,
    instance_names: list[str],
    instance_category: np.ndarray,
    categories: list[str],
    confidence: float = 0.95,
) -> dict[str, Any]:
    """Cells per instance, per category and for all categories from per-instance counts."""
    attempts, successes = np.asarray(attempts, int), np.asarray(successes, int)
    cats: dict[str, Any] = {}
    for c, name in enumerate(categories):
        mask = np.asarray(instance_category) == c
        if attempts[mask].sum() > 0:
            cats[name] = summarize_rate(int(successes[mask].sum()), int(attempts[mask].sum()), confidence)
    cats["all"] = summarize_rate(int(successes.sum()), int(attempts.sum()), confidence)
    return {
        "categories": cats,
        "instances": {
            name: summarize_rate(int(s), int(n), confidence)
            for name, n, s in zip(instance_names, attempts, successes, strict=True) if n > 0
        },
        "pregrasp_rate": pregrasp / max(int(attempts.sum()), 1),
    }  # fmt: skip


def start_results(
    success: np.ndarray,
    pregrasp: np.ndarray,
    start: np.ndarray,
    names: tuple[str, ...],
    confidence: float = 0.95,
) -> dict[str, Any]:
    """Success cell and pre-grasp rate of the attempts of each start pose class (``start`` indexes
    ``names``): where a policy fails, e.g. only on the objects that lie on their side."""
    out = {}
    for i, name in enumerate(names):
        mask = np.asarray(start) == i
        if mask.any():
            out[name] = {
                "success": summarize_rate(int(np.sum(success[mask])), int(mask.sum()), confidence),
                "pregrasp_rate": float(np.mean(pregrasp[mask])),
            }
    return out


def closest_results(
    pos: np.ndarray, rot: np.ndarray, gap: np.ndarray, category: np.ndarray, categories: list[str]
) -> dict[str, Any]:
    """Per category of ``categories`` (``category``: each attempt's index into it) and for all:
    ``{"n", "pos_median", "pos_p10", "rot_median", "gap_median", "gap_p10"}`` of the attempts'
    closest approach (:class:`fcg.evaluate.protocol.Attempts`; NaNs left out, None where all are)."""

    def finite(x: np.ndarray, mask: np.ndarray, q: float) -> float | None:
        x = x[mask][np.isfinite(x[mask])]
        return float(np.percentile(x, q)) if x.size else None

    def summary(mask: np.ndarray) -> dict[str, Any]:
        return {
            "n": int(mask.sum()),
            "pos_median": float(np.median(pos[mask])),
            "pos_p10": float(np.percentile(pos[mask], 10)),
            "rot_median": finite(rot, mask, 50),
            "gap_median": finite(gap, mask, 50),
            "gap_p10": finite(gap, mask, 10),
        }

    pos, rot, gap = (np.asarray(x, float) for x in (pos, rot, gap))
    category = np.asarray(category)
    out = {name: summary(category == c) for c, name in enumerate(categories) if np.any(category == c)}
    return {**out, "all": summary(np.ones(len(pos), bool))} if len(pos) else out


def _near(near: dict[str, Any] | None) -> str:
    if near is None:
        return "-"
    rot = "" if near["rot_median"] is None else f", {near['rot_median']:.2f} rad"
    gap = "" if near.get("gap_median") is None else f"; {near['gap_median']:.1f} tol [{near['gap_p10']:.1f}]"
    return f"{100 * near['pos_median']:.1f} cm [{100 * near['pos_p10']:.1f}]{rot}{gap}"


def _label(category: str) -> str:
    return "all" if category == "all" else category.replace("_", " ") + "s"


def _cell(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return "-"
    dagger = "" if cell["wald_reliable"] else " †"
    return f"{100 * cell['rate']:.1f} ± {100 * cell['wald_half_width']:.1f}{dagger}"


def _wilson(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return "-"
    return f"[{100 * cell['wilson_low']:.1f}, {100 * cell['wilson_high']:.1f}] (n={cell['n']})"


def _category_rows(categories, columns, splits, cell, key: str = "categories") -> list[str]:
    """One Markdown row per category: its label, then ``cell(splits[split][key][category])`` for
    every split column."""
    return [
        f"| {_label(cat)} | " + " | ".join(cell(splits[s][key].get(cat)) for s in columns) + " |"
        for cat in categories
    ]


def markdown(results: dict[str, Any]) -> str:
    splits = results["splits"]
    columns = [s for s in ("train", "test") if s in splits]
    categories: list[str] = []
    for s in columns:
        categories += [c for c in splits[s]["categories"] if c not in categories and c != "all"]
    categories.append("all")
    conf = round(100 * results["confidence"])
    title = results.get("representation", "").capitalize() or "Success"
    lines = [
        f"# Evaluation of run {results['run']} ({results['checkpoint']}, {results['env_steps']:,} env steps)",
        "",
        f"{results['attempts_per_object']} attempts per object, {results['episode_steps']} steps per attempt. "
        f"Success rates in %: mean ± {conf} % confidence interval (normal approximation, as in the paper).",
        "",
    ]
    stage = results.get("stage")
    if stage and not stage["protocol"]:
        lines += [
            f"**Not the paper's protocol**: attempts start from curriculum stage {stage['index']} "
            f"({stage['name']})'s placements.",
            "",
        ]
    if results.get("overrides"):
        changed = ", ".join(f"`{text}`" for text in results["overrides"])
        lines += [f"**Not the run's config**: evaluated with {changed}.", ""]
    if "dataset" in results:
        d = results["dataset"]
        other = d.get("trained_on") and d["trained_on"] != d["hash"]
        lines += [
            f"Dataset {d['root']} (hash {d['hash']})"
            + (f", **not** the one the policy was trained on ({d['trained_on']})." if other else "."),
            "",
        ]
    lines += [
        f"| {title} | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    lines += _category_rows(categories, columns, splits, _cell)
    lines += [
        "",
        "† fewer than 5 successes or failures: the normal approximation is unreliable there; "
        "see the Wilson score interval below.",
        "",
        f"{conf} % Wilson score intervals:",
        "",
        "| category | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    lines += _category_rows(categories, columns, splits, _wilson)
    if all(splits[s].get("closest") for s in columns):
        lines += [
            "",
            "Closest approach, per attempt: the smallest hand-to-grasp distance (median over the "
            "attempts, 10th percentile in brackets) and the rotation error at that step (median); "
            "after the semicolon the smallest target gap, r_T's pose conditions in units of their "
            "tolerances (max of D/T; below 1 they hold):",
            "",
            "| category | " + " | ".join(columns) + " |",
            "|---|" + "---|" * len(columns),
        ]
        lines += _category_rows(categories, columns, splits, _near, "closest")
    for s in columns:
        if splits[s].get("by_start"):
            lines += ["", f"By start pose ({s}):", "", "| object lies | attempts | success | pre-grasp reached |",
                      "|---|---|---|---|"]  # fmt: skip
            lines += [f"| {name} | {c['success']['n']} | {_cell(c['success'])} | {100 * c['pregrasp_rate']:.1f} % |"
                      for name, c in splits[s]["by_start"].items()]  # fmt: skip
        lines += ["", f"Per object ({s}), pre-grasp reached in {100 * splits[s]['pregrasp_rate']:.1f} % of attempts:", "",
                  "| object | success |", "|---|---|"]  # fmt: skip
        lines += [f"| {name} | {_cell(cell)} |" for name, cell in splits[s]["instances"].items()]
    return "\n".join(lines) + "\n"


def write_results(folder: str | Path, results: dict[str, Any], stem: str = "results") -> tuple[Path, Path]:
    folder = Path(folder)
    json_path, md_path = folder / f"{stem}.json", folder / f"{stem}.md"
    write_json(json_path, results)
    write_text(md_path, markdown(results))
    return json_path, md_path
