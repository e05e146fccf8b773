"""``fcg view``: replay recorded episodes (MCAP) in the browser with viser.

Panels: episode picker; timeline (frame slider, play/pause, speed, loop, jump to success/end);
status (step, time, stage, reward, success/termination); reward-term plot and flag plot, each with
a cursor at the current frame; layer toggles. Scene: the recorded bodies, a translucent ghost hand
at an explicit target grasp (or a marker + frame at a constraint target), the SDF query points
coloured by signed distance (red inside, white on the surface, blue outside), the hold points, and
a label when the episode has succeeded or terminated.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fcg.errors import RecordingError
from fcg.record import Episode, Recording, read_recording
from fcg.record.foxglove import signed_distance_colors
from fcg.viewer.render import SceneRenderer, add_sphere_batch

GHOST_COLOR = (60, 200, 110)
HOLD_COLOR = (250, 200, 40)
TARGET_COLOR = (255, 120, 0)
SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")
_PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
    "#000000",
    "#aa3377",
)
_CURSOR = "#e600e6"


def resolve_sources(target: str | Path, runs_root: str | Path = "runs") -> list[Path]:
    """A ``.mcap`` file, or a run (folder, id, id prefix or name) whose ``rollouts/*.mcap`` are replayed."""
    from fcg.runs.registry import Registry

    path = Path(target)
    if path.suffix == ".mcap" and not path.exists():
        raise RecordingError(f"{path}: no such recording")
    if path.is_file():
        if path.suffix != ".mcap":
            raise RecordingError(f"{path}: not an .mcap file")
        return [path]
    run = Registry(runs_root).get(str(target))
    rollouts = run.rollouts.resolve()
    files = sorted(p for p in rollouts.glob("*.mcap") if p.resolve().parent == rollouts)
    if not files:
        raise RecordingError(f"{run.rollouts}: no .mcap rollouts in this run")
    return files


def plot_range(series: Sequence[np.ndarray]) -> tuple[float, float]:
    """A fixed y range over the whole episode (5 % margin), so the cursor spans the plot."""
    finite = np.concatenate([s[np.isfinite(s)] for s in series] + [np.zeros(1)])
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-9:
        hi = lo + 1.0
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


def cursor_plot_data(
    x: np.ndarray, series: Sequence[np.ndarray], frame: int, y_range: tuple[float, float]
) -> tuple[np.ndarray, ...]:
    """uPlot data for ``series`` over ``x`` plus a cursor line at ``x[frame]``.

    uPlot's aligned data shares one x array and viser sends no gaps (NaN blanks a whole chart),
    so two samples are inserted just after ``x[frame]``: the series repeat their value there and
    the cursor series rises from below ``y_range`` to above it and back (clipped, so its base
    stays hidden). Non-finite values
    plot as 0.
    """
    lo, hi = y_range
    eps = 1e-3 * (float(x[-1] - x[0]) if len(x) > 1 else 1.0)
    x_out = np.insert(x.astype(np.float64), frame + 1, [x[frame] + eps, x[frame] + 2 * eps])
    ys = []
    for s in series:
        clean = np.nan_to_num(s.astype(np.float64), nan=0.0, posinf=hi, neginf=lo)
        ys.append(np.insert(clean, frame + 1, [clean[frame], clean[frame]]))
    span = hi - lo  # the cursor runs past both ends of the fixed range: uPlot clips it to the plot area
    cursor = np.full(len(x_out), lo - span)
    cursor[frame + 1] = hi + span
    return (x_out, *ys, cursor)


def first_index(flags: np.ndarray) -> int | None:
    hits = np.flatnonzero(flags)
    return int(hits[0]) if hits.size else None


class ReplayApp:
    """The replay server for ``files``; every GUI element is an attribute so tests can drive it."""

    def __init__(self, files: Sequence[str | Path], host: str = "127.0.0.1", port: int = 8080):
        import viser

        self.recordings: list[Recording] = [read_recording(f) for f in files]
        self.entries = [(r, e) for r in self.recordings for e in r.episodes]
        if not self.entries:
            raise RecordingError(f"{', '.join(str(f) for f in files)}: no intact episode to replay")
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large")
        self._lock = threading.RLock()
        self._recording: Recording | None = None
        self.episode: Episode | None = None
        self.renderer: SceneRenderer | None = None
        self.ghost: SceneRenderer | None = None
        self.frame = 0
        self._build_gui()
        self._build_markers()
        self._stop = threading.Event()
        self._player = threading.Thread(target=self._play_loop, name="fcg-replay-player", daemon=True)
        self._player.start()
        self.select_episode(0)

    # ---- layout -------------------------------------------------------------------------------
    def _labels(self) -> list[str]:
        labels = []
        for i, (rec, ep) in enumerate(self.entries):
            end = "success" if ep.success.any() else ("terminated" if ep.terminated.any() else "no success")
            labels.append(f"{i}: {rec.path.stem} #{ep.index} ({ep.n_steps} steps, {end})")
        return labels

    def _build_gui(self) -> None:
        gui = self.server.gui
        self.info = gui.add_markdown("")
        self.episode_picker = gui.add_dropdown("Episode", options=self._labels())
        self.episode_picker.on_update(
            lambda _: self.select_episode(self._labels().index(self.episode_picker.value))
        )
        with gui.add_folder("Timeline"):
            self.frame_slider = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
            self.frame_slider.on_update(lambda _: self.show_frame(int(self.frame_slider.value)))
            self.playing = gui.add_checkbox("Play", initial_value=False)
            self.speed = gui.add_dropdown("Speed", options=SPEEDS, initial_value="1x")
            self.loop = gui.add_checkbox("Loop", initial_value=True)
            self.jump_success = gui.add_button("Jump to success")
            self.jump_success.on_click(lambda _: self._jump(first_index(self.episode.success)))
            self.jump_end = gui.add_button("Jump to end")
            self.jump_end.on_click(lambda _: self._jump(self.episode.n_steps - 1))
        self.status = gui.add_markdown("")
        with gui.add_folder("Layers", order=1e6):  # below the plots, which are rebuilt per episode
            self.show_ghost = gui.add_checkbox("Target grasp", initial_value=True)
            self.show_sdf = gui.add_checkbox("SDF points", initial_value=True)
            self.show_hold = gui.add_checkbox("Hold points", initial_value=True)
            for box in (self.show_ghost, self.show_sdf, self.show_hold):
                box.on_update(lambda _: self.show_frame(self.frame))
        self.reward_plot = None
        self.flag_plot = None

    def _build_markers(self) -> None:
        scene = self.server.scene
        self.target_frame = scene.add_frame(
            "/target/frame", axes_length=0.06, axes_radius=0.003, visible=False
        )
        self.target_tip = scene.add_icosphere(
            "/target/index_tip", radius=0.008, color=TARGET_COLOR, visible=False
        )
        self.sdf_points = None
        self.hold_points = None
        self.event_label = scene.add_label("/event", text="", position=(0.0, 0.0, 0.0), visible=False)

    # ---- episodes -----------------------------------------------------------------------------
    def select_episode(self, entry: int) -> None:
        with self._lock:
            rec, ep = self.entries[entry]
            if rec is not self._recording:
                self._load_scene(rec)
            self.episode = ep
            self._load_ghost(ep)
            self._load_points(ep)
            label = self._labels()[entry]
            if self.episode_picker.value != label:
                self.episode_picker.value = label
            meta = rec.metadata
            self.info.content = (
                f"**{rec.path.name}**{' (truncated)' if rec.truncated else ''}  \n"
                f"run `{meta.get('run_id')}` · checkpoint `{meta.get('checkpoint')}`  \n"
                f"object `{meta.get('object_instance')}` · seed {meta.get('seed')} · "
                f"dataset `{meta.get('dataset_hash')}`"
            )
            self._build_plots(ep)
            self.frame_slider.max = max(ep.n_steps - 1, 1)
            self.frame_slider.disabled = ep.n_steps < 2
            self.frame = -1
            if self.frame_slider.value != 0:
                self.frame_slider.value = 0
            else:
                self.show_frame(0)

    def _load_scene(self, rec: Recording) -> None:
        if self.renderer is not None:
            self.renderer.remove()
        self.renderer = SceneRenderer(self.server, rec.scene, "/scene")
        self._recording = rec
        pos = rec.episodes[0].body_pos[0]
        centre = pos.mean(axis=0) if len(pos) else np.zeros(3)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + np.array([0.8, -0.8, 0.6]))
        self.event_label.position = tuple(centre + np.array([0.0, 0.0, 0.35]))

    def _load_ghost(self, ep: Episode) -> None:
        if self.ghost is not None:
            self.ghost.remove()
            self.ghost = None
        ghost = next((t["ghost"] for t in ep.targets or [] if t.get("ghost")), None)
        if ghost is not None:
            self.ghost = SceneRenderer(
                self.server,
                self._recording.scene,
                "/target/ghost",
                frames=ghost["frames"],
                color=GHOST_COLOR,
                opacity=0.35,
            )

    def _load_points(self, ep: Episode) -> None:
        for attr in ("sdf_points", "hold_points"):
            handle = getattr(self, attr)
            if handle is not None:
                handle.remove()
                setattr(self, attr, None)
        if ep.sdf_points is not None:
            self.sdf_points = add_sphere_batch(
                self.server, "/sdf_points", ep.sdf_points.shape[1], 0.006, (255, 255, 255)
            )
        if ep.hold_points is not None:
            self.hold_points = add_sphere_batch(
                self.server, "/hold_points", ep.hold_points.shape[1], 0.005, HOLD_COLOR
            )

    def _series(self, ep: Episode) -> tuple[list[str], list[np.ndarray], list[str], list[np.ndarray]]:
        reward_names = (["total"] if ep.reward_total is not None else []) + list(ep.rewards)
        reward_values = ([ep.reward_total] if ep.reward_total is not None else []) + list(ep.rewards.values())
        flag_names = ["success", "terminated", "truncated"] + (["stage"] if ep.stage is not None else [])
        flag_values = [ep.success.astype(float), ep.terminated.astype(float), ep.truncated.astype(float)]
        flag_values += [ep.stage.astype(float)] if ep.stage is not None else []
        return reward_names, reward_values, flag_names, flag_values

    def _build_plots(self, ep: Episode) -> None:
        for plot in (self.reward_plot, self.flag_plot):
            if plot is not None:
                plot.remove()
        self.reward_plot = self.flag_plot = None
        reward_names, reward_values, flag_names, flag_values = self._series(ep)
        x = np.arange(ep.n_steps, dtype=np.float64)

        def series(names: list[str]) -> tuple[dict, ...]:
            out = [{"label": "step"}]
            out += [
                {"label": n, "stroke": _PALETTE[i % len(_PALETTE)], "width": 1.5} for i, n in enumerate(names)
            ]
            return (*out, {"label": "now", "stroke": _CURSOR, "width": 2, "points": {"show": False}})

        if reward_names:
            self._reward_range = plot_range(reward_values)
            self.reward_plot = self.server.gui.add_uplot(
                cursor_plot_data(x, reward_values, 0, self._reward_range),
                series(reward_names),
                title="Reward terms",
                scales=self._scales(self._reward_range),
                aspect=1.4,
            )
        self._flag_range = plot_range(flag_values)
        self.flag_plot = self.server.gui.add_uplot(
            cursor_plot_data(x, flag_values, 0, self._flag_range),
            series(flag_names),
            title="Flags and stage",
            scales=self._scales(self._flag_range),
            aspect=2.5,
        )

    @staticmethod
    def _scales(y_range: tuple[float, float]) -> dict:
        return {"x": {"time": False}, "y": {"auto": False, "range": [y_range[0], y_range[1]]}}

    # ---- frames -------------------------------------------------------------------------------
    def show_frame(self, k: int) -> None:
        """Put every scene element and the plots' cursors at step ``k`` of the current episode."""
        with self._lock:
            ep = self.episode
            k = int(np.clip(k, 0, ep.n_steps - 1))
            self.frame = k
            with self.server.atomic():
                pos = np.concatenate([np.zeros((1, 3)), ep.body_pos[k]])
                quat = np.concatenate([[[1.0, 0.0, 0.0, 0.0]], ep.body_quat[k]])
                self.renderer.set_poses(pos, quat)
                self._show_target(ep, k)
                if self.sdf_points is not None:
                    self.sdf_points.batched_positions = ep.sdf_points[k].astype(np.float32)
                    self.sdf_points.batched_colors = signed_distance_colors(ep.sdf_distances[k])
                    self.sdf_points.visible = self.show_sdf.value
                if self.hold_points is not None:
                    self.hold_points.batched_positions = ep.hold_points[k].astype(np.float32)
                    self.hold_points.visible = self.show_hold.value
                self._show_events(ep, k)
                self._update_plots(ep, k)

    def _show_target(self, ep: Episode, k: int) -> None:
        target = ep.targets[k] if ep.targets else None
        visible = target is not None and self.show_ghost.value
        self.target_frame.visible = visible
        self.target_tip.visible = visible and target["kind"] == "constraint"
        if self.ghost is not None:
            self.ghost.set_visible(visible and target.get("ghost") is not None)
        if target is None:
            return
        self.target_frame.wxyz = tuple(target["hand_quat"])
        if target["kind"] == "constraint":
            self.target_frame.position = tuple(target["index_tip"])
            self.target_tip.position = tuple(target["index_tip"])
        else:
            self.target_frame.position = tuple(target["hand_pos"])
            if self.ghost is not None and target.get("ghost"):
                g = target["ghost"]
                order = [g["frames"].index(f) for f in self.ghost.frames]
                self.ghost.set_poses(np.asarray(g["positions"])[order], np.asarray(g["quats"])[order])

    def _show_events(self, ep: Episode, k: int) -> None:
        success, terminated = first_index(ep.success), first_index(ep.terminated)
        if success is not None and k >= success:
            self.event_label.text, self.event_label.visible = f"SUCCESS (step {success})", True
        elif terminated is not None and k >= terminated:
            self.event_label.text, self.event_label.visible = f"TERMINATED (step {terminated})", True
        else:
            self.event_label.visible = False
        reward = f"{ep.reward_total[k]:+.4f}" if ep.reward_total is not None else "-"
        stage = int(ep.stage[k]) if ep.stage is not None else "-"
        events = []
        if success is not None:
            events.append(f"success at step {success} ({ep.time[success]:.2f} s)")
        if terminated is not None:
            events.append(f"terminated at step {terminated} ({ep.time[terminated]:.2f} s)")
        self.status.content = (
            f"**step {k} / {ep.n_steps - 1}** · t = {ep.time[k]:.2f} s · stage {stage}  \n"
            f"reward {reward} · success {'yes' if ep.success[k] else 'no'} · "
            f"terminated {'yes' if ep.terminated[k] else 'no'}  \n"
            f"{'; '.join(events) or 'no success or termination in this episode'}"
        )

    def _update_plots(self, ep: Episode, k: int) -> None:
        reward_names, reward_values, _, flag_values = self._series(ep)
        x = np.arange(ep.n_steps, dtype=np.float64)
        if self.reward_plot is not None:
            self.reward_plot.data = cursor_plot_data(x, reward_values, k, self._reward_range)
        self.flag_plot.data = cursor_plot_data(x, flag_values, k, self._flag_range)

    def _jump(self, k: int | None) -> None:
        if k is not None:
            self.playing.value = False
            self.frame_slider.value = k

    # ---- playback -----------------------------------------------------------------------------
    def step_playback(self) -> bool:
        """Advance one frame as the player does; returns False when playback stops at the end."""
        ep = self.episode
        nxt = self.frame + 1
        if nxt >= ep.n_steps:
            if not self.loop.value:
                self.playing.value = False
                return False
            nxt = 0
        self.frame_slider.value = nxt
        return True

    def _play_loop(self) -> None:
        while not self._stop.is_set():
            if not self.playing.value or self.episode is None:
                self._stop.wait(0.05)
                continue
            ep = self.episode
            dt = float(np.median(np.diff(ep.time))) if ep.n_steps > 1 else 1.0 / 30.0
            start = time.monotonic()
            self.step_playback()
            speed = float(self.speed.value.rstrip("x"))
            self._stop.wait(max(dt / speed - (time.monotonic() - start), 0.0))

    def stop(self) -> None:
        self._stop.set()
        self._player.join(timeout=2)
        self.server.stop()


def serve(files: Sequence[Path], host: str, port: int) -> None:
    """Run the replay server until Ctrl+C."""
    app = ReplayApp(files, host=host, port=port)
    print(f"fcg view: http://{host}:{app.server.get_port()}  ({len(app.entries)} episode(s); Ctrl+C to stop)")
    try:
        while True:
            time.sleep(1.0)
    finally:
        app.stop()
