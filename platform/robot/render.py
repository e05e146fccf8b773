"""Offscreen PNG of the robot at its neutral pose (MuJoCo's renderer through OSMesa or EGL).

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, so the backend is
chosen here before the import: an explicit ``MUJOCO_GL`` wins; otherwise OSMesa (CPU, works
headless; Debian package ``libosmesa6``, installed by ``make system-deps``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fcg.errors import FcgError


class RenderError(FcgError):
    pass


def render_neutral_png(out: Path, width: int = 960, height: int = 720) -> str:
    """Write the neutral-pose image to ``out``; returns the GL backend used."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    import mujoco
    from PIL import Image

    from fcg.config import RobotConfig
    from fcg.robot import model as M
    from fcg.robot import scene as S
    from fcg.utils.atomic import atomic_open

    cfg = RobotConfig()
    spec = S.build_scene(None, cfg)
    spec.visual.global_.offwidth = max(width, 640)
    spec.visual.global_.offheight = max(height, 480)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:6] = M.NEUTRAL_ARM_Q
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # no GL context: name the backend and the fix
        raise RenderError(
            f"MUJOCO_GL={os.environ['MUJOCO_GL']}: cannot create a GL context ({exc}); "
            "install libosmesa6 (make system-deps) or set MUJOCO_GL=egl on a machine with a GPU"
        ) from None
    camera = mujoco.MjvCamera()
    camera.lookat[:] = np.asarray(cfg.base_pos) + [0.3, 0.0, 0.3]
    camera.distance, camera.azimuth, camera.elevation = 1.6, 140.0, -25.0
    renderer.update_scene(data, camera)
    pixels = renderer.render()
    renderer.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out, "wb") as f:
        Image.fromarray(pixels).save(f, format="PNG")
    return os.environ["MUJOCO_GL"]
