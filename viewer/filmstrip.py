"""A recorded episode as one PNG: a strip of frames rendered offscreen (``fcg view FILE --png OUT``).

For a report or a quick look without a browser. The MuJoCo model is rebuilt from the recording's
own scene description (each drawn geom on a mocap body per frame, no collisions), so any fcg
recording renders without its dataset or the robot code that made it. Frames are spread evenly
over the episode, the last one included; each is labelled with its step and, where it holds, the
episode's success. The camera looks at the object (the ``object`` frame, else the scene's middle)
from a fixed direction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fcg.errors import RecordingError
from fcg.record.mcap_io import Episode, read_recording
from fcg.record.scene import SceneDescription, geom_mesh
from fcg.robot.render import choose_gl, offscreen_renderer


def scene_model(scene: SceneDescription):
    """A MuJoCo model drawing ``scene``: one mocap body per moving frame, its geoms as the meshes
    the viewer draws (``geom_mesh``)."""
    choose_gl()
    import mujoco

    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    bodies = {"world": spec.worldbody}
    for name in scene.frames[1:]:
        bodies[name] = spec.worldbody.add_body(name=name, mocap=True)
    for i, geom in enumerate(scene.geoms):
        if geom.body not in bodies:
            raise RecordingError(f"geom {i} is on frame {geom.body!r}, which the recording does not move")
        vertices, faces = geom_mesh(geom)  # every kind as the viewer draws it: one size convention
        spec.add_mesh(name=f"mesh{i}", uservert=np.asarray(vertices, float).ravel().tolist(),
                      userface=np.asarray(faces, int).ravel().tolist())  # fmt: skip
        bodies[geom.body].add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh{i}", pos=geom.pos,
                                   quat=geom.quat, rgba=geom.rgba, contype=0, conaffinity=0)  # fmt: skip
    return spec.compile()


def frame_steps(n_steps: int, frames: int) -> list[int]:
    """``frames`` step indices spread evenly over ``n_steps``, first and last included (fewer if short)."""
    if n_steps < 1:
        raise RecordingError("the episode has no steps")
    return sorted({int(round(x)) for x in np.linspace(0, n_steps - 1, max(1, frames))})


def render_filmstrip(
    path: str | Path, out: str | Path, episode: int = 0, frames: int = 6, width: int = 400, height: int = 300
) -> Path:
    """Write ``frames`` frames of episode ``episode`` of the recording ``path`` side by side to ``out``."""
    choose_gl()  # before mujoco's first import, which fixes its GL backend
    import mujoco
    from PIL import Image, ImageDraw

    from fcg.utils.atomic import atomic_open

    recording = read_recording(path)
    if not 0 <= episode < len(recording.episodes):
        raise RecordingError(f"{path}: no episode {episode} (it has {len(recording.episodes)})")
    ep: Episode = recording.episodes[episode]
    model = scene_model(recording.scene)
    data = mujoco.MjData(model)
    mocap = [int(model.body_mocapid[model.body(name).id]) for name in ep.frames]
    renderer = offscreen_renderer(model, height, width)
    look = ep.frames.index("object") if "object" in ep.frames else None
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation = 0.75, -35.0
    # from the side of the line from the first frame (the robot's base) to the object, so the arm
    # reaching along it does not hide the object
    reach = (ep.body_pos[0, look] if look is not None else ep.body_pos[0].mean(axis=0)) - ep.body_pos[0, 0]
    camera.azimuth = float(np.degrees(np.arctan2(reach[1], reach[0]))) + 90.0
    tiles = []
    for step in frame_steps(ep.n_steps, frames):
        data.mocap_pos[mocap] = ep.body_pos[step]
        data.mocap_quat[mocap] = ep.body_quat[step]
        mujoco.mj_forward(model, data)
        camera.lookat[:] = ep.body_pos[step, look] if look is not None else ep.body_pos[step].mean(axis=0)
        renderer.update_scene(data, camera)
        tile = Image.fromarray(renderer.render())
        label = f"step {step + 1}/{ep.n_steps}" + ("  success" if ep.success[step] else "")
        draw = ImageDraw.Draw(tile)
        draw.rectangle(draw.textbbox((8, 6), label, font_size=14), fill=(0, 0, 0))
        draw.text((8, 6), label, fill=(255, 255, 255), font_size=14)
        tiles.append(tile)
    renderer.close()
    strip = Image.new("RGB", (width * len(tiles), height), "white")
    for i, tile in enumerate(tiles):
        strip.paste(tile, (i * width, 0))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out, "wb") as f:
        strip.save(f, format="PNG")
    return out
