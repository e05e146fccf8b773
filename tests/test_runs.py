"""Run registry: lifecycle statuses, unique ids, isolated folders, metrics round trip, compare PNG."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from fcg.config import load_config
from fcg.errors import RunError
from fcg.runs import registry as registry_module
from fcg.runs.compare import mean_confidence_interval, plot_comparison
from fcg.runs.metrics import MetricsWriter, read_metrics, truncate_metrics
from fcg.runs.registry import Registry, validate_name


@pytest.fixture
def registry(tmp_path):
    return Registry(tmp_path / "runs")


@pytest.fixture
def config():
    return load_config("smoke")


def test_create_writes_complete_record(registry, config):
    run = registry.create(config, name="demo", tags=["a", "b"], group="g1", command=["fcg", "train"])
    for sub in ("checkpoints", "eval", "rollouts"):
        assert (run.path / sub).is_dir()
    meta = run.meta()
    for key in (
        "id",
        "code",
        "packages",
        "python",
        "device",
        "seed",
        "host",
        "start_time",
        "status",
        "command",
    ):
        assert key in meta
    assert meta["name"] == "demo" and meta["tags"] == ["a", "b"] and meta["group"] == "g1"
    assert meta["packages"]["mujoco"] == "3.17.0"
    assert "commit" in meta["code"] and "dirty" in meta["code"]
    assert run.config() == config


def test_finished_status(registry, config):
    run = registry.create(config)
    with run.activate():
        assert run.meta()["status"] == "running"
    meta = run.meta()
    assert meta["status"] == "finished" and meta["end_time"]
    assert not (run.path / "error.txt").exists()


def test_failed_status_keeps_traceback(registry, config):
    run = registry.create(config)
    with pytest.raises(ZeroDivisionError), run.activate():
        _ = 1 / 0
    assert run.meta()["status"] == "failed"
    error = (run.path / "error.txt").read_text()
    assert "ZeroDivisionError" in error and "Traceback" in error


def test_ctrl_c_leaves_interrupted(registry, config):
    run = registry.create(config)
    with pytest.raises(KeyboardInterrupt), run.activate():
        raise KeyboardInterrupt
    assert run.meta()["status"] == "interrupted"


def test_sigterm_leaves_interrupted(tmp_path):
    """A real process, terminated from outside while running."""
    root = tmp_path / "runs"
    script = textwrap.dedent(
        f"""
        import time
        from fcg.config import load_config
        from fcg.runs.registry import Registry
        run = Registry({str(root)!r}).create(load_config("smoke"))
        with run.activate():
            print(run.path, flush=True)
            time.sleep(60)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    path = Path(proc.stdout.readline().strip())
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    assert json.loads((path / "meta.json").read_text())["status"] == "interrupted"


def test_same_second_runs_get_distinct_ids_and_folders(registry, config, monkeypatch):
    frozen = datetime(2026, 12, 13, 8, 0, 0, 0, tzinfo=UTC)

    class FrozenClock(datetime):
        @classmethod
        def now(cls, tz=None):
            return frozen

    monkeypatch.setattr(registry_module, "datetime", FrozenClock)
    runs = []
    threads = [threading.Thread(target=lambda: runs.append(registry.create(config))) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    ids = [r.id for r in runs]
    assert len(set(ids)) == 8 and all(i.startswith("20261213-080000-000000-") for i in ids)
    for i, run in enumerate(runs):  # each writes its own metrics; nobody sees another's
        with MetricsWriter(run.path, tensorboard=False) as w:
            w.log(i, {"x": float(i)})
    for i, run in enumerate(runs):
        assert [r["x"] for r in read_metrics(run.path)] == [float(i)]


def test_ids_sort_by_creation_time(registry, config):
    first = registry.create(config)
    second = registry.create(config)
    assert [r.id for r in registry.list()] == sorted([first.id, second.id]) == [first.id, second.id]


def test_metrics_round_trip_and_tensorboard(registry, config):
    run = registry.create(config)
    records = [{"train/success": 0.1 * i, "reward/r_T": float(i), "stage": i // 2} for i in range(5)]
    with run.metrics_writer(tensorboard=True) as writer:
        for i, rec in enumerate(records):
            writer.log(step=1000 * i, metrics=rec, wall_time=1.5 * i)
    back = read_metrics(run.path)
    assert [r["step"] for r in back] == [0, 1000, 2000, 3000, 4000]
    assert [r["wall_time"] for r in back] == [0.0, 1.5, 3.0, 4.5, 6.0]
    for rec, got in zip(records, back, strict=True):
        assert {k: got[k] for k in rec} == rec
    assert list(run.path.glob("events.out.tfevents.*")), "TensorBoard event file missing"


def test_non_finite_metrics_survive(registry, config):
    run = registry.create(config)
    with run.metrics_writer(tensorboard=False) as w:
        w.log(1, {"loss": float("nan"), "big": float("inf")})
    rec = read_metrics(run.path)[0]
    assert np.isnan(rec["loss"]) and rec["big"] == float("inf")


def test_torn_last_line_is_skipped(registry, config):
    run = registry.create(config)
    with run.metrics_writer(tensorboard=False) as w:
        w.log(1, {"a": 1.0})
        w.log(2, {"a": 2.0})
    with open(run.path / "metrics.jsonl", "a") as f:
        f.write('{"step": 3, "a": ')  # killed mid-write
    with pytest.warns(UserWarning, match="partial last line"):
        assert [r["step"] for r in read_metrics(run.path)] == [1, 2]
    truncate_metrics(run.path, max_step=1)
    assert [r["step"] for r in read_metrics(run.path)] == [1]


def test_get_by_prefix_name_and_errors(registry, config):
    run = registry.create(config, name="alpha")
    assert registry.get(run.id).path == run.path
    assert registry.get(run.id[:-2]).path == run.path
    assert registry.get("alpha").path == run.path
    assert registry.get(str(run.path)).path == run.path
    with pytest.raises(RunError, match="no run"):
        registry.get("nothing-here")
    with pytest.raises(RunError):
        registry.get("../../etc")


@pytest.mark.parametrize("bad", ["../escape", "a/b", "", ".hidden", "x" * 65, "tab\tname"])
def test_names_cannot_escape(bad):
    with pytest.raises(RunError):
        validate_name(bad)


def test_corrupt_meta_is_a_clear_error(registry, config):
    run = registry.create(config)
    run.meta_path.write_text("{not json")
    with pytest.raises(RunError, match="meta.json"):
        run.meta()


def test_remove_only_inside_root(registry, config, tmp_path):
    run = registry.create(config)
    registry.remove(run)
    assert not run.path.exists()
    outside = Registry(tmp_path / "other").create(config)
    with pytest.raises(RunError, match="outside"):
        registry.remove(outside)
    assert outside.path.exists()


def test_mean_confidence_interval_matches_hand_computation():
    mean, half = mean_confidence_interval([[1.0], [2.0], [3.0]])
    # n=3: sd=1, sem=1/sqrt(3), t(0.975, 2)=4.302653
    assert mean[0] == pytest.approx(2.0)
    assert half[0] == pytest.approx(4.302653 / np.sqrt(3), rel=1e-5)
    _, single = mean_confidence_interval([[1.0]])
    assert np.isnan(single[0])


def _make_group(registry, config, group, slope, seeds=3):
    for seed in range(seeds):
        run = registry.create(config, group=group, name=f"{group}-s{seed}")
        with run.metrics_writer(tensorboard=False) as w:
            for i in range(20):
                w.log(i * 100, {"train/success": min(1.0, slope * i + 0.01 * seed)}, wall_time=i * 2.0)


def test_compare_png_depends_on_data(registry, config, tmp_path):
    _make_group(registry, config, "fast", 0.05)
    _make_group(registry, config, "slow", 0.01)
    runs = registry.list()
    out_a = plot_comparison(runs, ["train/success"], tmp_path / "a.png")
    out_b = plot_comparison(runs[:3], ["train/success"], tmp_path / "b.png")
    data_a, data_b = out_a.read_bytes(), out_b.read_bytes()
    assert data_a[:8] == b"\x89PNG\r\n\x1a\n"
    assert data_a != data_b
    from PIL import Image

    pixels = np.asarray(Image.open(out_a).convert("L"))
    assert pixels.std() > 5  # not a blank canvas


def test_a_run_keeps_its_colour_in_a_panel_where_an_earlier_run_lacks_the_metric(registry, config):
    """Colours follow the compared runs, not the curves a panel happens to have: a metric logged
    only by the second run is drawn in the second run's colour (C1), as in its other panels."""
    from fcg.runs.compare import _group_curves

    _make_group(registry, config, "old", 0.05, seeds=1)
    new = registry.create(config, name="new")
    with new.metrics_writer(tensorboard=False) as w:
        for i in range(5):
            w.log(i * 100, {"train/success": 0.1 * i, "env/dist/tilt": 0.5}, wall_time=i * 2.0)
    runs = sorted(registry.list(), key=lambda r: r.meta()["name"] != "old-s0")
    assert [c.index for c in _group_curves(runs, "train/success")] == [0, 1]
    assert [c.index for c in _group_curves(runs, "env/dist/tilt")] == [1]


def test_trailing_mean_by_hand():
    from fcg.runs.compare import trailing_mean

    np.testing.assert_allclose(trailing_mean([1, 3, 5, 7], 2), [1, 2, 4, 6])
    np.testing.assert_allclose(trailing_mean([1, 3, 5, 7], 1), [1, 3, 5, 7])
    np.testing.assert_allclose(trailing_mean([2, np.nan, 4, 6], 3), [2, 2, 3, 5])  # NaN: missing
    assert np.isnan(trailing_mean([np.nan, np.nan, 1.0], 2)[1]) and trailing_mean([], 3).size == 0
    np.testing.assert_allclose(trailing_mean([1, 2], 10), [1, 1.5])  # a window past the start
    with pytest.raises(ValueError, match=">= 1"):
        trailing_mean([1.0], 0)


def test_smoothing_takes_out_an_episodes_saw_tooth_and_keeps_the_raw_rows(registry, config, tmp_path):
    """A trend under a period-4 saw-tooth (envs that began their episodes at once): the trailing
    mean over one period is the trend plus a constant lag, the raw rows stay on the curve."""
    from fcg.runs.compare import _group_curves

    run = registry.create(config, name="saw")
    trend = np.linspace(1.0, 0.2, 40)
    tooth = np.tile([0.06, 0.02, -0.02, -0.06], 10)
    with run.metrics_writer(tensorboard=False) as w:
        for i in range(40):
            w.log(i * 100, {"env/dist/pos": float(trend[i] + tooth[i])}, wall_time=i * 2.0)
    (raw,) = _group_curves([run], "env/dist/pos")
    (smooth,) = _group_curves([run], "env/dist/pos", smooth=4)
    assert raw.raw is None and np.abs(np.diff(raw.mean)).max() > 0.05  # the saw-tooth's jumps
    np.testing.assert_allclose(smooth.raw, raw.mean)
    lag = 1.5 * (trend[0] - trend[1])  # the window's centre lies 1.5 rows back
    np.testing.assert_allclose(smooth.mean[3:], trend[3:] + lag, atol=1e-9)
    assert plot_comparison([run], ["env/dist/pos"], tmp_path / "s.png", smooth=4).stat().st_size > 0


def test_compare_without_the_metric_is_an_error(registry, config, tmp_path):
    _make_group(registry, config, "g", 0.05, seeds=1)
    with pytest.raises(RunError, match="none of the runs"):
        plot_comparison(registry.list(), ["missing/metric"], tmp_path / "x.png")


def _fcg(args, cwd, input_text=None):
    exe = Path(sys.executable).parent / "fcg"
    env = dict(os.environ, COLUMNS="200")
    return subprocess.run(
        [exe, *args], cwd=cwd, capture_output=True, text=True, timeout=120, input=input_text, env=env
    )


def test_runs_cli_ls_show_compare_rm(registry, config, tmp_path):
    _make_group(registry, config, "grp", 0.05, seeds=2)
    root = str(registry.root)
    ls = _fcg(["runs", "ls", "--root", root], tmp_path)
    assert ls.returncode == 0 and "grp-s0" in ls.stdout and "grp-s1" in ls.stdout
    run_id = registry.list()[0].id
    show = _fcg(["runs", "show", run_id, "--root", root], tmp_path)
    assert show.returncode == 0 and "config equals preset" in show.stdout and "train/success" in show.stdout
    out = tmp_path / "cmp.png"
    cmp = _fcg(
        ["runs", "compare", "--group", "grp", "-m", "train/success", "-o", str(out), "--root", root], tmp_path
    )
    assert cmp.returncode == 0 and out.exists()
    keep = _fcg(["runs", "rm", run_id, "--root", root], tmp_path, input_text="n\n")
    assert keep.returncode == 0 and (registry.root / run_id).exists()
    gone = _fcg(["runs", "rm", run_id, "--yes", "--root", root], tmp_path)
    assert gone.returncode == 0 and not (registry.root / run_id).exists()
    missing = _fcg(["runs", "show", "nope", "--root", root], tmp_path)
    assert (
        missing.returncode == 2
        and missing.stderr.startswith("error: ")
        and len(missing.stderr.splitlines()) == 1
    )


def test_train_dry_run_prints_resolved_config(tmp_path):
    res = _fcg(["train", "--preset", "paper-explicit", "--dry-run", "--set", "ppo.num_envs=4096"], tmp_path)
    assert res.returncode == 0 and "num_envs: 4096" in res.stdout and "representation: explicit" in res.stdout
    bad = _fcg(["train", "--dry-run", "--set", "ppo.num_envz=1"], tmp_path)
    assert bad.returncode == 2 and "ppo.num_envs" in bad.stderr


def test_best_success_prefers_the_pooled_window_over_a_one_episode_line(registry, config):
    """A log line where 1 of 1 episodes succeeded must not make a 4 % run look like 100 %."""
    from fcg.runs.cli import _summary

    run = registry.create(config, name="noisy")
    with run.metrics_writer(tensorboard=False) as w:
        w.log(100, {"train/success": 0.0, "curriculum/window_success": 0.01})
        w.log(200, {"train/success": 1.0, "curriculum/window_success": 0.04})
        w.log(300, {"train/success": 0.02, "curriculum/window_success": 0.03})
    assert _summary(run) == {"steps": 300, "best_success": 0.04, "stage": None, "unchecked": False}
    old = registry.create(config, name="before-the-window-metric")
    with old.metrics_writer(tensorboard=False) as w:
        w.log(100, {"train/success": 0.5})
    assert _summary(old)["best_success"] == 0.5


def test_best_success_skips_a_window_of_too_few_episodes(registry, config):
    """A stage's first pooled window (1 of 1 episode) is not the run's best."""
    from fcg.runs.cli import MIN_WINDOW_EPISODES, _summary

    run = registry.create(config, name="few")
    with run.metrics_writer(tensorboard=False) as w:
        w.log(100, {"curriculum/window_success": 1.0, "curriculum/window_episodes": 1.0})
        w.log(
            200, {"curriculum/window_success": 0.05, "curriculum/window_episodes": float(MIN_WINDOW_EPISODES)}
        )
        w.log(300, {"curriculum/window_success": 0.03, "curriculum/window_episodes": 400.0})
    assert _summary(run)["best_success"] == 0.05
    old = registry.create(config, name="few-before-the-count")  # logged without window_episodes
    with old.metrics_writer(tensorboard=False) as w:
        w.log(100, {"curriculum/window_success": 1.0, "train/episodes": 1.0})
        w.log(200, {"curriculum/window_success": 0.05, "train/episodes": float(MIN_WINDOW_EPISODES)})
    assert _summary(old)["best_success"] == 0.05  # at most 1 episode in the first window


def test_best_success_is_the_last_stage_reached(registry, config, tmp_path):
    """96 % in the easy first stage must not stand as the best of a run at 2 % in the full task."""
    from fcg.runs.cli import _best_cell, _summary

    run = registry.create(config, name="two-stages")
    with run.metrics_writer(tensorboard=False) as w:
        w.log(100, {"curriculum/stage": 0, "curriculum/window_success": 0.96})
        w.log(200, {"curriculum/stage": 1, "curriculum/window_success": float("nan")})
        w.log(300, {"curriculum/stage": 1, "curriculum/window_success": 0.02})
        w.log(400, {"curriculum/stage": 1, "curriculum/window_success": 0.015})
    summary = _summary(run)
    assert summary == {"steps": 400, "best_success": 0.02, "stage": 1, "unchecked": True}
    name = config.curriculum.stages[1].name
    assert _best_cell(run, summary["best_success"], 1) == f"2.0 % ({name})"
    assert _best_cell(run, 0.5, 7) == "50.0 % (stage 7)"  # a stage the config does not have
    assert _best_cell(run, 0.02, 1, unchecked=True) == f"2.0 % ({name}) *"
    counted = registry.create(config, name="two-stages-counted")
    with counted.metrics_writer(tensorboard=False) as w:
        w.log(
            100,
            {"curriculum/stage": 0, "curriculum/window_success": 0.96, "curriculum/window_episodes": 400.0},
        )
        w.log(
            200,
            {"curriculum/stage": 1, "curriculum/window_success": 0.02, "curriculum/window_episodes": 400.0},
        )
    assert _summary(counted)["unchecked"] is False  # logged with its count: nothing to mark


def test_step_tick_labels_are_short():
    from fcg.runs.compare import _short_count

    assert [_short_count(v) for v in (0, 500, 20_000, 140_000, 1_500_000, 2e9)] == [
        "0", "500", "20k", "140k", "1.5M", "2G"
    ]  # fmt: skip


def test_duration_of_an_export_is_its_sources_training_time():
    from fcg.runs.cli import _duration

    span = {"start_time": "2026-12-01T10:00:00+00:00", "end_time": "2026-12-01T10:01:05+00:00"}
    assert _duration(span) == "0:01:05"
    assert _duration({**span, "exported_from": {"train_wall_time": 1651.8}}) == "0:27:31"
    assert _duration({"start_time": "2026-12-01T10:00:00+00:00"}) == "-"
