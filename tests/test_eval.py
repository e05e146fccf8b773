"""Confidence intervals against hand-computed values, the results table, the protocol's bookkeeping."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import load_config
from fcg.evaluate.protocol import run_attempts
from fcg.evaluate.stats import summarize_rate, wald_interval, wald_reliable, wilson_interval
from fcg.evaluate.table import closest_results, markdown, split_results, start_results
from fcg.train.toy import ToyReachEnv


@pytest.mark.parametrize(
    "successes, n, rate, half",
    [  # the paper's Table (explicit): its numbers are the normal approximation's
        (960, 1000, 96.0, 1.2),  # drills, train: 1.96 * sqrt(0.96 * 0.04 / 1000) = 1.215 %
        (283, 300, 94.3, 2.6),  # drills, test
        (2931, 3000, 97.7, 0.5),  # all, train
    ],
)
def test_wald_reproduces_the_papers_intervals(successes, n, rate, half):
    p, h = wald_interval(successes, n)
    assert round(100 * p, 1) == rate and round(100 * h, 1) == half


def test_wald_hand_value():
    p, h = wald_interval(50, 100)
    assert p == 0.5 and h == pytest.approx(1.959964 * 0.05, rel=1e-6)


def test_wilson_hand_values():
    # 5/10: centre (0.5 + z^2/20) / (1 + z^2/10) = 0.5, half = z sqrt(0.025 + z^2/400) / (1 + z^2/10)
    low, high = wilson_interval(5, 10)
    assert low == pytest.approx(0.236593, abs=1e-5) and high == pytest.approx(0.763407, abs=1e-5)
    # 0/10: [0, z^2 / (n + z^2)] = [0, 3.841459 / 13.841459]
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.277535, abs=1e-5)
    low, high = wilson_interval(10, 10)
    assert high == pytest.approx(1.0) and low == pytest.approx(1 - 0.277535, abs=1e-5)


def test_interval_input_checks_and_reliability():
    with pytest.raises(ValueError):
        wald_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)
    assert not wald_reliable(98, 100) and wald_reliable(95, 100)
    cell = summarize_rate(7, 10)
    assert cell["n"] == 10 and cell["wilson_low"] < cell["rate"] < cell["wilson_high"]


def _results():
    names = ["drill_00", "spray_bottle_00", "mug_00", "drill_01", "spray_bottle_01", "mug_01"]
    cats = ["drill", "spray_bottle", "mug"]
    index = np.arange(6) % 3
    train = split_results([500] * 6, [480, 490, 497, 480, 487, 496], 2950, names, index, cats)
    test = split_results([300, 300, 300], [283, 277, 287], 880, ["drill_02", "spray_bottle_02", "mug_02"],
                         np.arange(3), cats)  # fmt: skip
    return {"run": "r1", "checkpoint": "ckpt-000000000100.npz", "env_steps": 100, "representation": "explicit",
            "attempts_per_object": 100, "episode_steps": 300, "confidence": 0.95,
            "splits": {"train": train, "test": test}}  # fmt: skip


def test_table_has_the_papers_layout():
    text = markdown(_results())
    lines = text.splitlines()
    header = lines.index("| Explicit | train | test |")
    rows = lines[header + 2 : header + 6]
    assert [r.split("|")[1].strip() for r in rows] == ["drills", "spray bottles", "mugs", "all"]
    assert rows[0] == "| drills | 96.0 ± 1.2 | 94.3 ± 2.6 |"  # 960/1000 and 283/300, as in the paper
    assert "99.3 ± 0.5" in rows[2]  # mugs train 993/1000
    assert all(len(r.split("|")) == 5 for r in rows)
    assert "Wilson" in text and "| drill_02 |" in text


def _first_batch_start(env, rng):
    """The toy env's start distances (``dist/pos``) of run_attempts' first batch with ``rng``,
    stage 1: its reset key, as make_batch_runner splits it."""
    k_reset, _ = jax.random.split(jax.random.fold_in(rng, 0))
    return np.asarray(env.reset(k_reset, 1).metrics["dist/pos"])


def test_protocol_gives_every_object_exactly_n_attempts():
    config = load_config("toy", ["env.split=train"])
    env = ToyReachEnv(config, num_envs=12, mode="eval")  # 6 objects, 2 slots each per batch
    act = lambda obs, key: jnp.zeros((obs.shape[0], 11))  # noqa: E731 - stands still: never succeeds
    seen = []
    out = run_attempts(env, act, jax.random.PRNGKey(0), attempts=5, stage=1, steps=10,
                       progress=lambda done, total: seen.append((done, total)))  # 3 batches, 1 surplus  # fmt: skip
    assert seen == [(0, 3), (1, 3), (2, 3), (3, 3)]  # before the first batch (which compiles), then each
    n, s = out.counts(env.num_instances)
    assert n.tolist() == [5] * 6 and s.tolist() == [0] * 6
    assert np.all(out.steps == 10)  # nobody ended early
    assert np.all(out.start == -1)  # the toy env has no start pose classes
    # standing still, each attempt's closest approach is where it started (batch 0: the first 12)
    start = _first_batch_start(env, jax.random.PRNGKey(0))
    np.testing.assert_allclose(out.closest_pos[:12], start, rtol=1e-6)
    assert np.all(np.isnan(out.closest_rot)) and np.all(np.isnan(out.closest_gap))  # the toy env has neither
    # moving one way from the same starts, some attempts come nearer than they started
    push = lambda obs, key: jnp.ones((obs.shape[0], 11))  # noqa: E731
    moved = run_attempts(env, push, jax.random.PRNGKey(0), attempts=2, stage=1, steps=10)
    assert np.any(moved.closest_pos < start - 0.01) and np.all(moved.closest_pos > 0)


class _NanAtThirdStep:
    """The toy env, whose third step in every slot ends as the MJX env ends a NaN step: done, its
    distances zeroed (``safe``), ``nan_reset`` set."""

    def __init__(self, env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def with_shared(self, shared):
        return self

    def reset(self, rng, stage=0):
        state = self.env.reset(rng, stage)
        return state.replace(metrics={**state.metrics, "nan_reset": jnp.zeros(self.env.num_envs)})

    def step(self, state, action):
        after = self.env.step(state, action)
        bad = state.info["step"] == 2
        metrics = {**after.metrics, "dist/pos": jnp.where(bad, 0.0, after.metrics["dist/pos"]),
                   "nan_reset": bad.astype(jnp.float32)}  # fmt: skip
        return after.replace(metrics=metrics, done=after.done | bad)


def test_a_nan_steps_zeroed_distance_is_not_the_closest_approach():
    config = load_config("toy")
    env = ToyReachEnv(config, num_envs=12, mode="eval")
    act = lambda obs, key: jnp.zeros((obs.shape[0], 11))  # noqa: E731 - stands still
    out = run_attempts(_NanAtThirdStep(env), act, jax.random.PRNGKey(0), attempts=2, stage=1, steps=10)
    assert np.all(out.steps == 3)  # every attempt ended at its NaN step
    start = _first_batch_start(env, jax.random.PRNGKey(0))
    np.testing.assert_allclose(out.closest_pos, start, rtol=1e-6)  # its first two steps', not 0


def test_closest_approach_is_summarised_per_category_and_tabled():
    pos = np.array([0.10, 0.20, 0.30, 0.40, 0.05])
    rot = np.array([0.5, 0.7, 1.0, np.nan, np.nan])
    gap = np.array([10.0, 20.0, 30.0, 40.0, np.nan])
    near = closest_results(pos, rot, gap, np.array([0, 0, 1, 1, 2]), ["drill", "spray_bottle", "mug"])
    assert near["drill"] == {"n": 2, "pos_median": pytest.approx(0.15), "pos_p10": pytest.approx(0.11),
                             "rot_median": pytest.approx(0.6), "gap_median": pytest.approx(15.0),
                             "gap_p10": pytest.approx(11.0)}  # fmt: skip
    assert near["spray_bottle"]["rot_median"] == pytest.approx(1.0)  # NaNs left out
    assert near["mug"]["rot_median"] is None and near["mug"]["gap_median"] is None and near["all"]["n"] == 5
    results = _results()
    for split in ("train", "test"):
        results["splits"][split]["closest"] = near
    lines = markdown(results).splitlines()
    row = next(i for i, line in enumerate(lines) if line.startswith("Closest approach"))
    assert (
        lines[row + 4]
        == "| drills | 15.0 cm [11.0], 0.60 rad; 15.0 tol [11.0] | 15.0 cm [11.0], 0.60 rad; 15.0 tol [11.0] |"
    )
    assert lines[row + 6] == "| mugs | 5.0 cm [5.0] | 5.0 cm [5.0] |"
    assert not any(line.startswith("Closest approach") for line in markdown(_results()).splitlines())


def test_by_start_pose_splits_the_attempts_by_how_the_object_lay():
    success = np.array([1, 1, 0, 0, 0, 1, 0, 0], bool)
    pregrasp = np.array([1, 1, 1, 0, 0, 1, 1, 0], bool)
    start = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    out = start_results(success, pregrasp, start, ("upright", "left side", "right side", "never drawn"))
    assert list(out) == ["upright", "left side", "right side"]  # a class without attempts is left out
    assert (out["upright"]["success"]["n"], out["upright"]["success"]["successes"]) == (3, 2)
    assert out["left side"]["success"]["rate"] == 0.0 and out["left side"]["pregrasp_rate"] == 0.0
    assert out["right side"]["pregrasp_rate"] == pytest.approx(2 / 3)
    results = _results()
    results["splits"]["train"]["by_start"] = out
    lines = markdown(results).splitlines()
    row = lines.index("| object lies | attempts | success | pre-grasp reached |")
    assert lines[row + 2].startswith("| upright | 3 | 66.7 ± ") and lines[row + 2].endswith("| 100.0 % |")
    assert lines[row + 3].startswith("| left side | 2 | 0.0 ± 0.0 †")
