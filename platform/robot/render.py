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


def offscreen_renderer(model, height: int, width: int):
    """``mujoco.Renderer`` for ``model`` (its offscreen buffer grown to fit), or a RenderError that
    names the GL backend and the fix. Import mujoco through here (or after :func:`choose_gl`)."""
    choose_gl()
    import mujoco

    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # no GL context: name the backend and the fix
        wanted, loaded = os.environ["MUJOCO_GL"], mujoco.GLContext.__module__.rsplit(".", 1)[-1]
        if loaded != wanted:
            raise RenderError(
                f"mujoco was imported with its {loaded} GL backend before MUJOCO_GL={wanted} was set: "
                "set MUJOCO_GL before the first import of mujoco"
            ) from None
        raise RenderError(
            f"MUJOCO_GL={wanted}: cannot create a GL context ({exc}); "
            "install libosmesa6 (make system-deps) or set MUJOCO_GL=egl on a machine with a GPU"
        ) from None


def choose_gl() -> str:
    """The GL backend: an explicit ``MUJOCO_GL`` wins, else OSMesa (headless CPU)."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return os.environ["MUJOCO_GL"]


def render_neutral_png(out: Path, width: int = 960, height: int = 720, hand_closeup: bool = False) -> str:
    """Write the neutral-pose image to ``out``; returns the GL backend used. ``hand_closeup``: the
    hand seen from below with the thumb opposed and the fingers half closed, sites drawn."""
    choose_gl()
    import mujoco
    from PIL import Image

    from fcg.config import RobotConfig
    from fcg.robot import model as M
    from fcg.robot import scene as S
    from fcg.utils.atomic import atomic_open

    cfg = RobotConfig()
    model = S.build_scene(None, cfg).compile()
    data = mujoco.MjData(model)
    data.qpos[:6] = M.NEUTRAL_ARM_Q
    if hand_closeup:
        from fcg.robot import hand

        data.qpos[6:17] = hand.expand_joints([1.4, 0.3, 0.6, 0.8, 1.0])
    mujoco.mj_forward(model, data)
    renderer = offscreen_renderer(model, height, width)
    camera = mujoco.MjvCamera()
    option = mujoco.MjvOption()
    if hand_closeup:
        camera.lookat[:] = data.site_xpos[model.site("hand").id]
        camera.distance, camera.azimuth, camera.elevation = 0.35, 160.0, 55.0
        option.sitegroup[:] = 1
    else:
        camera.lookat[:] = np.asarray(cfg.base_pos) + [0.3, 0.0, 0.3]
        camera.distance, camera.azimuth, camera.elevation = 1.6, 140.0, -25.0
    renderer.update_scene(data, camera, option)
    pixels = renderer.render()
    renderer.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out, "wb") as f:
        Image.fromarray(pixels).save(f, format="PNG")
    return os.environ["MUJOCO_GL"]
