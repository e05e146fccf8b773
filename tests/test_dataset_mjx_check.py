"""The bake's MJX grip check (fcg.dataset_tools.mjx_check): which grasp it keeps, what it writes."""

import json
import shutil

import numpy as np
import pytest

from fcg.dataset_tools.mjx_check import choose, mjx_check


def test_choose_keeps_the_most_held_and_the_better_ranked_on_a_tie():
    assert choose([1, 3, 3]) == 1
    assert choose([2, 2, 0]) == 0
    assert choose([0, 0]) == 0  # nothing holds: the CPU check's choice stays


def _shifted(grasps: dict, dz: float) -> dict:
    """The same grasp with the hand (and the constraint's index tip) ``dz`` m higher."""
    out = json.loads(json.dumps(grasps))
    out["explicit"]["hand_pos"][2] += dz
    out["constraint"]["index_tip"][2] += dz
    return out


@pytest.mark.slow  # the eval-mode env's compile: ~2 min here
def test_the_check_replaces_a_grasp_mjx_does_not_hold_and_then_skips(smoke_dataset, tmp_path):
    """A decoy ranked first (the drill's grasp 30 cm above the drill: the hand closes on air)
    loses to the real grasp; grasps.json and meta.json say so; a second run plays nothing."""
    source = smoke_dataset.dataset.root
    folder = tmp_path / "drill" / "drill_000"
    shutil.copytree(f"{source}/drill/drill_000", folder)
    meta = json.loads((folder / "meta.json").read_text())
    real = meta["grip"]["candidates"][0]
    meta["grip"]["candidates"] = [{**real, "grasps": _shifted(real["grasps"], 0.3)}, real]
    (folder / "meta.json").write_text(json.dumps(meta))
    (folder / "grasps.json").write_text(json.dumps(meta["grip"]["candidates"][0]["grasps"]))

    summary = mjx_check(tmp_path, seeds=2)
    held = summary["held"]["drill_000"]
    assert held[1] >= 1, f"the drill's own grasp never held in MJX: {held}"
    assert held[0] == 0 and summary["changed"] == ["drill_000"] and summary["slots"] == 2
    written = json.loads((folder / "grasps.json").read_text())
    np.testing.assert_allclose(written["explicit"]["hand_pos"], real["grasps"]["explicit"]["hand_pos"])
    after = json.loads((folder / "meta.json").read_text())
    assert after["grip"]["mjx"]["chosen"] == 1 and after["grip"]["mjx"]["held"] == held
    assert not list(tmp_path.glob("drill/.*"))  # no temporary folder left behind

    stamp = (folder / "meta.json").stat().st_mtime_ns
    again = mjx_check(tmp_path, seeds=2)
    assert again["skipped"] and again["held"] == summary["held"] and again["changed"] == []
    assert (folder / "meta.json").stat().st_mtime_ns == stamp


def test_validate_names_a_grasp_mjx_never_held():
    from fcg.dataset_tools.manifest import _mjx_problem

    text = _mjx_problem({"mjx": {"held": [0, 0], "seeds": 3, "chosen": 0, "key": ""}})
    assert "none of its CPU-passing candidates (2)" in text and "3 attempts each" in text
