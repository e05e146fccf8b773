"""``fcg robot show`` writes a PNG of the neutral pose (in a subprocess: the GL backend is chosen
when MuJoCo is first imported)."""

import subprocess
import sys

import numpy as np
from PIL import Image


def test_robot_show_writes_png(tmp_path):
    out = tmp_path / "robot.png"
    proc = subprocess.run(
        [sys.executable, "-m", "fcg", "robot", "show", "--out", str(out), "--width", "320", "--height", "240"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    pixels = np.asarray(Image.open(out))
    assert pixels.shape == (240, 320, 3)
    assert pixels.std() > 10  # an actual scene, not a blank frame
