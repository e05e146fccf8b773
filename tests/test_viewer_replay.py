"""The replay viewer driven server-side: GUI values set here, scene handles checked."""

from __future__ import annotations

import time

import numpy as np
import pytest
from _viewer_models import scene_model
from test_record import META, _simulate

from fcg.errors import RecordingError, RunError
from fcg.record import EpisodeWriter
from fcg.record.foxglove import signed_distance_colors
from fcg.record.poses import compose
from fcg.viewer.replay import ReplayApp, cursor_plot_data, plot_range, resolve_sources


def write_recording(path, episodes=((0, 8), (1, 6))):
    """Episodes ``(seed, steps)``: even seeds target an explicit grasp, odd seeds a constraint; the last step succeeds."""
    model = scene_model()
    with EpisodeWriter(path, model, META) as writer:
        for seed, n in episodes:
            writer.begin_episode({"seed": seed})
            for step in _simulate(model, n, seed=seed):
                writer.add_step(**step)
    return path


@pytest.fixture
def app(tmp_path):
    app = ReplayApp([write_recording(tmp_path / "ep.mcap")], port=0)
    yield app
    app.stop()


def _instances(app, frame_name):
    """World positions of the geoms on ``frame_name`` as the renderer drew them."""
    frame = app.renderer.frames.index(frame_name)
    out = []
    for group in app.renderer.groups:
        for i in np.flatnonzero(group.frame_index == frame):
            out.append(np.asarray(group.handle.batched_positions)[i])
    return np.array(out)


def test_timeline_moves_bodies_and_points(app):
    ep = app.episode
    assert app.frame == 0 and app.frame_slider.max == ep.n_steps - 1
    app.frame_slider.value = 5
    assert app.frame == 5
    b = ep.frames.index("index_distal")
    geom_pos = [g.pos for g in app._recording.scene.geoms if g.body == "index_distal"][0]
    expected, _ = compose(ep.body_pos[5, b], ep.body_quat[5, b], geom_pos, np.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(_instances(app, "index_distal")[0], expected, atol=1e-5)
    np.testing.assert_allclose(app.sdf_points.batched_positions, ep.sdf_points[5], atol=1e-5)
    np.testing.assert_array_equal(app.sdf_points.batched_colors, signed_distance_colors(ep.sdf_distances[5]))
    np.testing.assert_allclose(app.hold_points.batched_positions, ep.hold_points[5], atol=1e-5)
    assert "step 5 / 7" in app.status.content
    # the plot cursor sits at frame 5: it peaks at the first of two samples inserted right after x = 5
    x = np.asarray(app.reward_plot.data[0])
    cursor = np.asarray(app.reward_plot.data[-1])
    assert int(np.argmax(cursor)) == 6 and x[5] == 5 and 5 < x[6] < x[7] < 5.1 < x[8] == 6
    assert len(app.reward_plot.data) == 1 + 11 + 1  # x, total + 10 terms, cursor
    assert all(np.isfinite(np.asarray(d)).all() for d in app.reward_plot.data)
    assert app.reward_plot.scales["x"]["time"] is False


def test_explicit_target_shows_ghost_and_success_label(app):
    ep = app.episode
    assert ep.targets[0]["kind"] == "explicit" and app.ghost is not None
    app.frame_slider.value = 2
    ghost = ep.targets[2]["ghost"]
    palm = app.ghost.frames.index("palm")
    palm_pos = np.asarray(ghost["positions"][ghost["frames"].index("palm")])
    palm_quat = np.asarray(ghost["quats"][ghost["frames"].index("palm")])
    palm_geoms = {tuple(np.round(g.pos, 6)) for g in app._recording.scene.geoms if g.body == "palm"}
    drawn = set()
    for group in app.ghost.groups:
        assert group.handle.opacity == pytest.approx(0.35)
        for i in np.flatnonzero(group.frame_index == palm):
            drawn.add(tuple(np.round(group.local_pos[i], 6)))
            expected, _ = compose(palm_pos, palm_quat, group.local_pos[i], group.local_quat[i])
            np.testing.assert_allclose(group.handle.batched_positions[i], expected, atol=1e-5)
    assert drawn == palm_geoms  # every palm geom drawn once, at the ghost palm's pose
    assert app.target_frame.visible and not app.target_tip.visible
    assert not app.event_label.visible
    app._jump(int(np.flatnonzero(ep.success)[0]))
    assert app.event_label.visible and "SUCCESS" in app.event_label.text
    app.show_ghost.value = False
    assert not app.target_frame.visible and all(not g.handle.visible for g in app.ghost.groups)


def test_episode_picker_switches_to_constraint_target(app):
    app.episode_picker.value = app.episode_picker.options[1]
    ep = app.episode
    assert ep.index == 1 and app.ghost is None and app.frame_slider.max == ep.n_steps - 1
    app.frame_slider.value = 3
    assert app.target_tip.visible
    np.testing.assert_allclose(app.target_tip.position, ep.targets[3]["index_tip"])


def test_playback_loops_and_stops(app):
    app.frame_slider.value = app.episode.n_steps - 1
    app.loop.value = True
    assert app.step_playback() and app.frame == 0
    app.frame_slider.value = app.episode.n_steps - 1
    app.loop.value = False
    app.playing.value = True
    assert not app.step_playback() and not app.playing.value
    app.frame_slider.value = 0
    app.speed.value = "4x"
    app.playing.value = True
    deadline = time.monotonic() + 5
    while app.frame < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    app.playing.value = False
    assert app.frame >= 3  # the player thread advanced the timeline


def test_cursor_plot_data_inserts_two_samples():
    x = np.arange(4.0)
    values = np.array([0.0, 1.0, -2.0, np.nan])
    y_range = plot_range([values])
    assert y_range == pytest.approx((-2.15, 1.15))
    data = cursor_plot_data(x, [values], 2, y_range)
    assert [len(d) for d in data] == [6, 6, 6]
    np.testing.assert_allclose(data[0][[0, 1, 2, 5]], [0, 1, 2, 3])
    np.testing.assert_allclose(data[1], [0, 1, -2, -2, -2, 0])  # NaN plots as 0
    np.testing.assert_allclose(data[2], [-5.45, -5.45, -5.45, 4.45, -5.45, -5.45])


def test_signed_distance_colors():
    colors = signed_distance_colors(np.array([-1.0, 0.0, 1.0, np.nan, -0.01]))
    assert colors[0].tolist() == [220, 30, 30] and colors[1].tolist() == [255, 255, 255]
    assert colors[2].tolist() == [30, 80, 220] and colors[3].tolist() == [128, 128, 128]
    assert colors[4][0] > colors[4][2]  # half-way inside: reddish


def test_resolve_sources_for_files_and_runs(tmp_path):
    from fcg.config import Config
    from fcg.runs.registry import Registry

    f = write_recording(tmp_path / "a.mcap", episodes=((0, 2),))
    assert resolve_sources(f) == [f]
    run = Registry(tmp_path / "runs").create(Config(), name="demo", command=["test"])
    with pytest.raises(RecordingError, match="no .mcap"):
        resolve_sources(run.path)
    write_recording(run.rollouts / "eval_000.mcap", episodes=((0, 2),))
    (run.rollouts / "notes.txt").write_text("x")
    assert [p.name for p in resolve_sources(run.id, tmp_path / "runs")] == ["eval_000.mcap"]
    assert resolve_sources("demo", tmp_path / "runs")[0].name == "eval_000.mcap"
    with pytest.raises(RunError):
        resolve_sources("../../etc", tmp_path / "runs")
    bad = tmp_path / "x.txt"
    bad.write_text("x")
    with pytest.raises(RecordingError, match="x.txt"):
        resolve_sources(bad)


def test_cli_reports_bad_input_as_one_line(tmp_path, capsys):
    from fcg.cli import main

    for argv in (
        ["view", str(tmp_path / "missing.mcap")],
        ["dataset", "annotate", str(tmp_path / "no_dataset")],
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and str(tmp_path) in err and "\n" not in err
