"""``fcg dataset annotate``: place a functional grasp on an object in the browser and save it.

The object sits at the origin in its own frame, so everything shown and saved is in the object
frame (docs/architecture.md). Drag the hand with the 6D gizmo, set the 5 actuated joints with
sliders, drag the index-fingertip target (the constraint representation). Live feedback: the
signed distance of every fingertip and finger middle to the object surface (from the baked
``sdf.npz``) and a penetration warning when any point of the hand's surface lies inside the object.
Save writes ``<instance>/grasps.json`` atomically after validation; Undo steps back through edits.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from fcg.dataset_tools.grasps import ConstraintGrasp, ExplicitGrasp, Grasps, load_grasps, save_grasps
from fcg.errors import DatasetError, FcgError
from fcg.record.hand import MjHand
from fcg.record.poses import compose, quat_normalize
from fcg.record.scene import geom_mesh, scene_from_model
from fcg.viewer.render import SceneRenderer
from fcg.viewer.sdf import SdfGrid

PENETRATION_TOLERANCE = 0.001  # metres: deeper than this counts as penetration
MAX_SURFACE_POINTS = 3000
UNDO_MERGE_S = 1.0  # edits of one control within this many seconds are one undo step
PALM_DOWN = (0.0, 1.0, 0.0, 0.0)  # hand z (palm normal) pointing along world -z


def list_instances(dataset: str | Path) -> dict[str, Path]:
    """``category/instance`` -> folder, for every ``<dataset>/<category>/<instance>/visual.obj`` inside the dataset."""
    root = Path(dataset).resolve()
    if not root.is_dir():
        raise DatasetError(f"{dataset}: no such dataset folder")
    found = {}
    for visual in sorted(root.glob("*/*/visual.obj")):
        folder = visual.parent
        if folder.resolve().parent.parent != root:  # a symlink leading out of the dataset
            continue
        found[f"{folder.parent.name}/{folder.name}"] = folder
    if not found:
        raise DatasetError(f"{dataset}: no instances (expected <category>/<instance>/visual.obj)")
    return found


def resolve_instance(instances: dict[str, Path], wanted: str) -> str:
    """An instance key from ``category/instance`` or a unique bare instance name."""
    if wanted in instances:
        return wanted
    matches = [k for k in instances if k.split("/", 1)[1] == wanted]
    if len(matches) == 1:
        return matches[0]
    raise DatasetError(
        f"instance {wanted!r}: {'ambiguous' if matches else 'not in the dataset'} "
        f"(known: {', '.join(list(instances)[:8])})"
    )


def load_hand_model(xml: str | Path | None = None) -> Any:
    """The hand to annotate with: an MJCF file with a ``hand`` site, or the project's robot
    (``fcg.robot.model``; only its hand subtree is drawn and posed)."""
    import mujoco

    if xml is None:
        from fcg.config import RobotConfig
        from fcg.robot.model import robot_spec

        return robot_spec(RobotConfig()).compile()
    try:
        return mujoco.MjModel.from_xml_path(str(xml))
    except ValueError as exc:
        raise DatasetError(f"{xml}: cannot load hand model ({exc})") from exc


@dataclass(frozen=True)
class GraspState:
    hand_pos: tuple[float, ...]
    hand_quat: tuple[float, ...]
    joints: tuple[float, ...]
    index_tip: tuple[float, ...]


class _HandSurface:
    """Points on the hand's geoms (vertices plus area-weighted samples), fixed in their bodies:
    what penetration is checked on."""

    def __init__(self, scene, frames: list[str]):
        import trimesh

        index = {f: i for i, f in enumerate(frames)}
        meshes = [(g, trimesh.Trimesh(*geom_mesh(g), process=False)) for g in scene.geoms if g.body in index]
        total_area = sum(m.area for _, m in meshes)
        frame_idx, pts = [], []
        for k, (geom, mesh) in enumerate(meshes):
            count = max(8, int(MAX_SURFACE_POINTS * mesh.area / total_area))
            samples, _ = trimesh.sample.sample_surface(
                mesh, count, seed=k
            )  # fixed seed: same check every time
            local = np.concatenate([np.asarray(mesh.vertices), samples])
            body_pts, _ = compose(geom.pos, geom.quat, local, np.tile(geom.quat, (len(local), 1)))
            pts.append(body_pts)
            frame_idx.append(np.full(len(local), index[geom.body]))
        self.points, self.frame_index = np.concatenate(pts), np.concatenate(frame_idx)

    def world(self, body_pos: np.ndarray, body_quat: np.ndarray) -> np.ndarray:
        pos, _ = compose(
            body_pos[self.frame_index], body_quat[self.frame_index], self.points, body_quat[self.frame_index]
        )
        return pos


class AnnotateApp:
    """The annotation server; GUI handles are attributes so tests can drive it server-side."""

    def __init__(
        self,
        dataset: str | Path,
        instance: str | None = None,
        hand_model: Any = None,
        host: str = "127.0.0.1",
        port: int = 8080,
    ):
        import viser

        self.dataset = Path(dataset)
        self.instances = list_instances(dataset)
        first = resolve_instance(self.instances, instance) if instance else next(iter(self.instances))
        self.hand = MjHand(hand_model if hand_model is not None else load_hand_model())
        hand_scene = scene_from_model(self.hand.model)
        self.surface = _HandSurface(hand_scene, self.hand.body_names)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large")
        self._lock = threading.RLock()
        self.undo_stack: list[GraspState] = []
        self._last_edit: tuple[str, float] = ("", 0.0)
        self._loading = False
        self._shown: GraspState | None = None
        self.feedback: dict[str, Any] = {}
        self.hand_renderer = SceneRenderer(self.server, hand_scene, "/hand", frames=self.hand.body_names)
        self.hand_gizmo = self.server.scene.add_transform_controls(
            "/hand_gizmo", scale=0.12, depth_test=False
        )
        self.hand_gizmo.on_update(lambda event: self.on_hand_gizmo(event.phase))
        self.target_gizmo = self.server.scene.add_transform_controls(
            "/index_target", scale=0.06, disable_rotations=True, depth_test=False
        )
        self.target_gizmo.on_update(lambda event: self.on_target_gizmo(event.phase))
        self.target_marker = self.server.scene.add_icosphere(
            "/index_target/marker", radius=0.006, color=(255, 120, 0)
        )
        self.object_handle = None
        self._build_gui()
        self.load_instance(first)

    # ---- GUI ----------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        self.instance_picker = gui.add_dropdown("Instance", options=list(self.instances))
        self.instance_picker.on_update(
            lambda _: None if self._loading else self.load_instance(self.instance_picker.value)
        )
        with gui.add_folder("Finger joints (rad)"):
            self.joint_sliders = []
            for k, (name, (lo, hi)) in enumerate(
                zip(self.hand.joint_names, self.hand.joint_range, strict=True)
            ):
                slider = gui.add_slider(
                    name, min=float(lo), max=float(hi), step=0.01, initial_value=float(lo)
                )
                slider.on_update(lambda _, k=k: self.on_joint_slider(k))
                self.joint_sliders.append(slider)
        with gui.add_folder("Index fingertip target"):
            self.snap_target = gui.add_button("Target = current index tip")
            self.snap_target.on_click(lambda _: self.snap_target_to_tip())
        self.feedback_md = gui.add_markdown("")
        self.warning_md = gui.add_markdown("")
        self.save_button = gui.add_button("Save grasp", color="green")
        self.save_button.on_click(lambda _: self.save())
        self.undo_button = gui.add_button("Undo")
        self.undo_button.on_click(lambda _: self.undo())
        self.reload_button = gui.add_button("Reload from file")
        self.reload_button.on_click(lambda _: self.load_instance(self.instance_key))
        self.status_md = gui.add_markdown("")

    # ---- state --------------------------------------------------------------------------------
    @property
    def grasps_path(self) -> Path:
        return self.instances[self.instance_key] / "grasps.json"

    def state(self) -> GraspState:
        return GraspState(
            tuple(float(v) for v in self.hand_gizmo.position),
            tuple(float(v) for v in quat_normalize(np.asarray(self.hand_gizmo.wxyz))),
            tuple(float(s.value) for s in self.joint_sliders),
            tuple(float(v) for v in self.target_gizmo.position),
        )

    def set_state(self, state: GraspState) -> None:
        self._loading = True
        try:
            self.hand_gizmo.position, self.hand_gizmo.wxyz = state.hand_pos, state.hand_quat
            for slider, q in zip(self.joint_sliders, state.joints, strict=True):
                slider.value = float(q)
            self.target_gizmo.position = state.index_tip
        finally:
            self._loading = False
        self.refresh()

    def _remember(self, source: str) -> None:
        """Push the state before an edit; consecutive edits of one control within a second merge."""
        now = time.monotonic()
        last_source, last_time = self._last_edit
        self._last_edit = (source, now)
        if source == last_source and now - last_time < UNDO_MERGE_S:
            return
        if self._shown is not None and (not self.undo_stack or self.undo_stack[-1] != self._shown):
            self.undo_stack.append(self._shown)

    def load_instance(self, key: str) -> None:
        with self._lock:
            key = resolve_instance(self.instances, key)
            self.instance_key = key
            folder = self.instances[key]
            self.sdf = SdfGrid.load(folder / "sdf.npz")
            self._show_object(folder / "visual.obj")
            if self.instance_picker.value != key:
                self._loading = True
                self.instance_picker.value = key
                self._loading = False
            self.undo_stack.clear()
            self._shown = None
            path = folder / "grasps.json"
            grasps = load_grasps(path, self._bounds()) if path.exists() else Grasps()
            state = self._default_state()
            if grasps.explicit is not None:
                e = grasps.explicit
                joints = np.clip(e.joints, self.hand.joint_range[:, 0], self.hand.joint_range[:, 1])
                state = replace(
                    state, hand_pos=e.hand_pos, hand_quat=e.hand_quat, joints=tuple(map(float, joints))
                )
            if grasps.constraint is not None:
                state = replace(state, index_tip=grasps.constraint.index_tip)
                if grasps.explicit is None:
                    state = replace(state, hand_quat=grasps.constraint.hand_quat)
            self.set_state(state)
            loaded = grasps.explicit is not None or grasps.constraint is not None
            self.status_md.content = f"`{key}`: {'loaded ' + path.name if loaded else 'no annotation yet'}"

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's bounding box (object frame): saved targets must lie near it."""
        return self._object_bounds[0], self._object_bounds[1]

    def _default_state(self) -> GraspState:
        """Palm down 8 cm above the object's top centre, hand open, the index target on the top."""
        cx, cy = (float(v) for v in self._object_bounds.mean(axis=0)[:2])
        top = float(self._object_bounds[1][2])
        open_hand = tuple(float(lo) for lo in self.hand.joint_range[:, 0])
        return GraspState((cx, cy, top + 0.08), PALM_DOWN, open_hand, (cx, cy, top))

    def _show_object(self, visual: Path) -> None:
        import trimesh

        try:
            mesh = trimesh.load(visual, force="mesh", process=False)
        except Exception as exc:  # trimesh raises many types on broken files
            raise DatasetError(f"{visual}: cannot load mesh ({exc})") from exc
        if self.object_handle is not None:
            self.object_handle.remove()
        self.object_handle = self.server.scene.add_mesh_simple(
            "/object",
            vertices=np.asarray(mesh.vertices, dtype=np.float32),
            faces=np.asarray(mesh.faces, dtype=np.uint32),
            color=(110, 150, 210),
            opacity=0.85,
        )
        self._object_bounds = np.asarray(mesh.bounds)
        centre = self._object_bounds.mean(axis=0)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + np.array([0.35, -0.35, 0.3]))

    # ---- events -------------------------------------------------------------------------------
    def on_hand_gizmo(self, phase: str) -> None:
        if phase == "start":
            self._remember("hand_gizmo_drag")
        self.refresh()

    def on_target_gizmo(self, phase: str) -> None:
        if phase == "start":
            self._remember("target_gizmo_drag")
        self.refresh()

    def on_joint_slider(self, k: int) -> None:
        if not self._loading:
            self._remember(f"joint{k}")
            self.refresh()

    def snap_target_to_tip(self) -> None:
        tip = self.feedback.get("tips", {}).get("tip_index")
        if tip is not None:
            self._remember("snap")
            self.target_gizmo.position = tuple(tip)
            self.refresh()

    def undo(self) -> bool:
        if not self.undo_stack:
            self.status_md.content = "nothing to undo"
            return False
        state = self.undo_stack.pop()
        self._last_edit = ("", 0.0)
        self.set_state(state)
        return True

    # ---- feedback -----------------------------------------------------------------------------
    def refresh(self) -> None:
        """Draw the hand at the current state and recompute the distances and the penetration check."""
        if self._loading:
            return
        with self._lock:
            state = self.state()
            pose = self.hand.pose(state.hand_pos, state.hand_quat, state.joints)
            self.hand_renderer.set_poses(pose.body_pos, pose.body_quat)
            names = sorted(n for n in pose.sites if n.startswith(("tip_", "mid_")))
            distances = (
                dict(zip(names, self.sdf(np.array([pose.sites[n] for n in names])), strict=True))
                if names
                else {}
            )
            surface = self.sdf(self.surface.world(pose.body_pos, pose.body_quat))
            inside = surface < -PENETRATION_TOLERANCE
            tip = pose.sites.get("tip_index")
            self.feedback = {
                "distances": distances,
                "tips": {n: pose.sites[n] for n in names},
                "penetrating_points": int(inside.sum()),
                "deepest": float(-surface.min()) if inside.any() else 0.0,
                "index_to_target": float(np.linalg.norm(np.asarray(state.index_tip) - tip))
                if tip is not None
                else None,
            }
            rows = ["| site | signed distance |", "|---|---|"]
            rows += [f"| {n} | {1000 * d:+.1f} mm |" for n, d in distances.items()]
            if self.feedback["index_to_target"] is not None:
                rows.append(f"| index tip to target | {1000 * self.feedback['index_to_target']:.1f} mm |")
            self.feedback_md.content = "\n".join(rows)
            self.warning_md.content = (
                f"**Penetration:** {self.feedback['penetrating_points']} hand surface points inside the object, "
                f"deepest {1000 * self.feedback['deepest']:.1f} mm"
                if inside.any()
                else "No penetration."
            )
            self._shown = state

    def save(self) -> dict[str, Any] | None:
        """Validate and write both representations to the instance's ``grasps.json``; None on error."""
        with self._lock:
            state = self.state()
            grasps = Grasps(
                explicit=ExplicitGrasp(state.hand_pos, state.hand_quat, state.joints),
                constraint=ConstraintGrasp(state.index_tip, state.hand_quat),
            )
            try:
                save_grasps(self.grasps_path, grasps, self._bounds())
            except FcgError as exc:
                self.status_md.content = f"**Not saved:** {exc}"
                return None
            saved = json.loads(self.grasps_path.read_text())
            note = " (with penetration!)" if self.feedback.get("penetrating_points") else ""
            self.status_md.content = (
                f"Saved `{self.instance_key}/grasps.json`{note} at {time.strftime('%H:%M:%S')}"
            )
            return saved

    def stop(self) -> None:
        self.server.stop()


def serve(dataset: Path, instance: str | None, hand_xml: Path | None, host: str, port: int) -> None:
    app = AnnotateApp(
        dataset, instance, hand_model=load_hand_model(hand_xml) if hand_xml else None, host=host, port=port
    )
    print(
        f"fcg dataset annotate: http://{host}:{app.server.get_port()}  ({len(app.instances)} instance(s); Ctrl+C to stop)"
    )
    try:
        while True:
            time.sleep(1.0)
    finally:
        app.stop()
