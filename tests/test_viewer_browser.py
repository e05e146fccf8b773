"""Both apps in a real headless Chromium (Debian's package) driven by playwright.

WebGL renders through SwiftShader (software). Screenshots go to ``tmp_path``; with
``FCG_SCREENSHOTS_DIR=docs`` (``make screenshots``) they are also copied there for the docs.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not Path(CHROMIUM).exists(), reason="needs Debian's chromium (make setup installs it)"
    ),
]
# NOTES.md's flags, plus explicit software WebGL (SwiftShader via ANGLE): renders here without a GPU.
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
# Taller for the docs' screenshots (plots visible); smaller by default, software rendering is slow.
VIEWPORT = {"width": 1100, "height": 1050 if os.environ.get("FCG_SCREENSHOTS_DIR") else 720}


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS)
        yield b
        b.close()


def _publish(path: Path) -> None:
    target = os.environ.get("FCG_SCREENSHOTS_DIR")
    if target:
        shutil.copy(path, Path(target) / path.name)


def _pixels(png: bytes) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def _colours(px: np.ndarray) -> int:
    packed = (px[..., 0].astype(np.int32) << 16) | (px[..., 1].astype(np.int32) << 8) | px[..., 2]
    return len(np.unique(packed))


def _settled_canvas(page, timeout: float = 90.0) -> np.ndarray:
    """Canvas pixels once two screenshots 0.5 s apart agree (the scene has arrived and rendered).
    Software WebGL on a loaded 2-core machine can take half a minute for the first frame."""
    canvas = page.locator("canvas").first
    deadline = time.monotonic() + timeout
    last = _pixels(canvas.screenshot())
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = _pixels(canvas.screenshot())
        if _colours(now) > 50 and np.abs(now - last).max(axis=-1).mean() < 0.5:
            return now
        last = now
    return last


def _changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b).max(axis=-1) > 30).mean())


def _wait_for_change(page, reference: np.ndarray, fraction: float, timeout: float = 90.0) -> np.ndarray:
    """Settled canvas pixels once more than ``fraction`` of them differ from ``reference``."""
    deadline = time.monotonic() + timeout
    while True:
        now = _settled_canvas(page)
        if _changed_fraction(now, reference) > fraction or time.monotonic() > deadline:
            return now
        time.sleep(0.5)


def _open(browser, port: int):
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_selector("canvas", timeout=30_000)
    return page


def _dismiss_notifications(page) -> None:
    """Close viser's "software WebGL" notice so it does not cover the screenshots."""
    for button in page.locator(".mantine-Notification-closeButton").all():
        button.click()


def test_replay_page_renders_and_timeline_changes_frame(browser, tmp_path):
    import mujoco
    from _viewer_models import ARM_JOINT, scene_model
    from fcg.record import EpisodeWriter
    from fcg.viewer.replay import ReplayApp
    from test_record import META

    model = scene_model()
    data = mujoco.MjData(model)
    path = tmp_path / "rollout.mcap"
    with EpisodeWriter(path, model, META) as writer:
        for k in range(20):  # the arm swings 1.9 rad and the fingers close: frames differ visibly
            data.qpos[model.joint(ARM_JOINT).qposadr[0]] = 0.1 * k
            data.ctrl[:] = 0.08 * k
            mujoco.mj_step(model, data, nstep=5)
            writer.add_mj_step(
                data,
                rewards={"r_reach": -0.01 * k, "r_lift": 0.0},
                success=k >= 15,
                sdf_points=data.xpos[1:11],
                sdf_distances=np.linspace(-0.02, 0.02, 10),
                hold_points=data.xpos[-6:],
                target={
                    "kind": "explicit",
                    "hand_pos": [0.6, 0.0, 0.2],
                    "hand_quat": [0, 1, 0, 0],
                    "joints": [0.3, 0.3, 0.8, 0.8, 0.8],
                },
            )
    app = ReplayApp([path], port=0)
    try:
        page = _open(browser, app.server.get_port())
        t0 = time.monotonic()
        first = _settled_canvas(page)
        print(f"replay page settled in {time.monotonic() - t0:.1f} s")
        _dismiss_notifications(page)
        colours = _colours(first)
        assert colours > 50, f"canvas looks blank ({colours} colours)"
        page.screenshot(path=str(tmp_path / "viewer_replay.png"))
        # move the timeline in the browser: focus the frame slider and press End
        slider = page.get_by_role("slider").first
        slider.focus()
        page.keyboard.press("End")
        deadline = time.monotonic() + 10
        while app.frame != 19 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert app.frame == 19, "the browser's slider did not reach the server"
        last = _wait_for_change(page, first, 0.005)
        changed = _changed_fraction(last, first)
        assert changed > 0.005, f"only {changed:.4%} of the canvas changed between frame 0 and 19"
        page.screenshot(path=str(tmp_path / "viewer_replay_end.png"))
        page.close()
    finally:
        app.stop()
    _publish(tmp_path / "viewer_replay.png")
    _publish(tmp_path / "viewer_replay_end.png")


def test_annotation_page_saves_a_grasp(browser, tmp_path):
    from fcg.dataset_tools.grasps import load_grasps
    from fcg.viewer.annotate import AnnotateApp
    from test_viewer_annotate import make_dataset

    app = AnnotateApp(make_dataset(tmp_path / "ds"), instance="mug_000", port=0)
    try:
        page = _open(browser, app.server.get_port())
        _settled_canvas(page)
        _dismiss_notifications(page)
        thumb = page.get_by_role("slider").first  # thumb opposition
        thumb.focus()
        page.keyboard.press("End")
        deadline = time.monotonic() + 10
        while app.joint_sliders[0].value < app.hand.joint_range[0, 1] - 1e-6 and time.monotonic() < deadline:
            time.sleep(0.1)
        page.get_by_role("button", name="Save grasp").click()
        deadline = time.monotonic() + 10
        while not app.grasps_path.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert app.grasps_path.exists(), f"clicking Save grasp wrote nothing: {app.status_md.content}"
        saved = load_grasps(app.grasps_path)
        assert saved.explicit.joints[0] == pytest.approx(app.hand.joint_range[0, 1])
        assert json.loads(app.grasps_path.read_text())["constraint"]["hand_quat"] == [0.0, 1.0, 0.0, 0.0]
        page.wait_for_function("() => document.body.innerText.includes('Saved')", timeout=10_000)
        _settled_canvas(page)
        page.screenshot(path=str(tmp_path / "viewer_annotate.png"))
        page.close()
    finally:
        app.stop()
    _publish(tmp_path / "viewer_annotate.png")
