"""Bake, manifest and validate on a tiny dataset: warm re-bake is a no-op, tampering is caught,
a bad import writes nothing, artifacts are reused per step."""

from __future__ import annotations

import importlib
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from fcg.config import CoacdConfig, DatasetConfig, SdfConfig
from fcg.dataset_tools.bake import bake_dataset, import_files
from fcg.dataset_tools.collision import check_batchable, load_collision
from fcg.dataset_tools.manifest import load_manifest, validate
from fcg.dataset_tools.sdf import load_sdf
from fcg.errors import DatasetError

FAST_COACD = CoacdConfig(
    resolution=300, mcts_iterations=10, mcts_nodes=5, mcts_max_depth=1, preprocess_resolution=20
)


def tiny_config(root: Path, **changes) -> DatasetConfig:
    base = dict(
        name="tiny", root=str(root), categories=["drill"], instances_per_category=2, train_per_category=1,
        workers=2, coacd=FAST_COACD, sdf=SdfConfig(resolution=24), mjx_seeds=0,
    )  # fmt: skip
    return DatasetConfig(**{**base, **changes})


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    home = tmp_path_factory.mktemp("fcg_home")
    old = os.environ.get("FCG_HOME")
    os.environ["FCG_HOME"] = str(home)  # the CoACD cache lives here, not in ~/.cache
    root = home / "datasets" / "tiny"
    config = tiny_config(root)
    summary = bake_dataset(config)
    yield config, root, summary
    if old is None:
        del os.environ["FCG_HOME"]
    else:
        os.environ["FCG_HOME"] = old


def _mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def test_layout_and_manifest(baked):
    config, root, summary = baked
    assert summary["failed"] == {} and len(summary["baked"]) == 2
    manifest = load_manifest(root)
    assert manifest["splits"] == {"train": ["drill_000"], "test": ["drill_001"]}
    assert manifest["settings"]["hulls_per_object"] == 4
    for instance, entry in manifest["instances"].items():
        folder = root / entry["path"]
        assert entry["path"] == f"drill/{instance}"
        assert sorted(entry["artifacts"]) == [
            "collision.npz",
            "grasps.json",
            "meta.json",
            "sdf.npz",
            "visual.obj",
        ]
        hulls = load_collision(folder / "collision.npz")
        assert hulls.dtype == np.float32 and check_batchable(hulls, 4, 16) == []
        grid = load_sdf(folder / "sdf.npz")
        assert grid.sdf.dtype == np.float32 and max(grid.sdf.shape) == 24 and (grid.sdf < 0).any()
        meta = json.loads((folder / "meta.json").read_text())
        assert meta["mass"]["method"] == "mesh" and meta["mass"]["volume"] > 1e-4
        assert 0 < meta["collision"]["volume_iou"] <= 1
        assert "trigger_point" in meta["parts"]
        mesh = trimesh.load(folder / "visual.obj", force="mesh", process=False)
        np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0, atol=1e-6)  # object frame: bbox centre
    _, problems = validate(root)
    # the grip test's verdict is recorded and reported: a problem exactly where no grasp held
    failing = {i for i, e in manifest["instances"].items() if e.get("grip_ok") is False}
    assert all("grip_ok" in e for e in manifest["instances"].values())
    assert {p.instance for p in problems if _grip(p)} == failing
    assert _others(problems) == []
    from fcg.cli import main

    for strict, code in (([], 0), (["--strict"], 2 if failing else 0)):  # grip failures: warnings
        with pytest.raises(SystemExit) as info:
            main(["dataset", "validate", str(root), *strict])
        assert info.value.code in ((0, None) if code == 0 else (code,))


def _grip(problem) -> bool:
    return "the explicit target grasp" in problem.reason and problem.warning


def _others(problems) -> list:
    """Problems other than the grip test's verdict (docs/dataset.md: no automatic grasp holds yet)."""
    return [p for p in problems if not _grip(p)]


def test_warm_rebake_is_a_no_op(baked):
    config, root, _ = baked
    before = _mtimes(root)
    started = time.perf_counter()
    summary = bake_dataset(config)
    assert time.perf_counter() - started < 10
    assert summary["baked"] == [] and sorted(summary["skipped"]) == ["drill_000", "drill_001"]
    assert _mtimes(root) == before  # not a byte rewritten, manifest included


@pytest.mark.slow  # a second bake with its grip checks: 80 s here
def test_a_second_bake_of_the_same_settings_has_the_same_hash(baked, tmp_path):
    """The dataset hash names what a run trained on: a bake elsewhere (a fresh clone) of the same
    settings must give the same bytes, so no timing or date may enter an artifact."""
    from fcg.dataset_tools.paths import dataset_hash

    config, root, _ = baked
    again = tmp_path / "again"
    assert bake_dataset(config.model_copy(update={"root": str(again)}))["failed"] == {}
    assert dataset_hash(again) == dataset_hash(root) != ""


def test_tampered_artifact_is_caught_and_rebaked(baked):
    config, root, _ = baked
    sdf_path = root / "drill" / "drill_001" / "sdf.npz"
    good = sdf_path.read_bytes()
    sdf_path.write_bytes(good[:-10] + b"0123456789")
    _, problems = validate(root)
    problems = _others(problems)
    assert [(p.instance, "sdf.npz does not match" in p.reason) for p in problems][0] == ("drill_001", True)
    summary = bake_dataset(config)  # the bake notices and rebuilds just that instance
    assert [b["id"] for b in summary["baked"]] == ["drill_001"]
    assert _others(validate(root)[1]) == []


def test_changed_sdf_setting_reuses_the_collision_artifact_and_the_checked_grasps(baked):
    """An SDF setting changes neither the hulls nor the grasps: the grip check (most of a bake's
    time) is not run again; a grasps.json edited since the bake is checked and rewritten."""
    config, root, _ = baked
    folder = root / "drill" / "drill_000"
    hulls_before, grasps_before = (
        (folder / "collision.npz").read_bytes(),
        (folder / "grasps.json").read_bytes(),
    )
    grip_before = json.loads((folder / "meta.json").read_text())["grip"]
    summary = bake_dataset(config.model_copy(update={"sdf": SdfConfig(resolution=20)}))
    assert sorted(b["id"] for b in summary["baked"]) == ["drill_000", "drill_001"]
    assert [b["grip_checked"] for b in summary["baked"]] == [False, False]
    assert (folder / "collision.npz").read_bytes() == hulls_before
    assert (folder / "grasps.json").read_bytes() == grasps_before
    assert json.loads((folder / "meta.json").read_text())["grip"] == grip_before
    assert max(load_sdf(folder / "sdf.npz").sdf.shape) == 20
    edited = folder / "grasps.json"
    edited.write_text(edited.read_text().replace("{", "{ ", 1))  # same grasps, other bytes
    summary = bake_dataset(config)  # back to the fixture's settings
    checked = {b["id"]: b["grip_checked"] for b in summary["baked"]}
    assert checked == {"drill_000": True, "drill_001": False}
    assert (folder / "grasps.json").read_bytes() == grasps_before


def test_import_into_the_dataset_then_validate_reports_missing_grasps(baked, tmp_path):
    config, root, _ = baked
    source = tmp_path / "box_mm.stl"
    trimesh.creation.box((60, 200, 120)).export(source)  # millimetres, long axis along y
    before = source.read_bytes()
    (meta,) = import_files([source], "drill", config, up="z", forward="y", split="test")
    assert source.read_bytes() == before
    assert meta["import"]["scale"] == 0.001 and any("mm" in w for w in meta["warnings"])
    np.testing.assert_allclose(meta["bbox_max"], [0.1, 0.03, 0.06], atol=1e-6)
    manifest, problems = validate(root)
    assert "drill_import_box_mm" in manifest["splits"]["test"]
    problems = _others(problems)
    assert [(p.instance, "no grasps.json" in p.reason) for p in problems] == [("drill_import_box_mm", True)]

    from fcg.cli import main

    with pytest.raises(SystemExit) as info:
        main(["dataset", "validate", str(root)])
    assert info.value.code == 2
    # a re-bake of the generated part keeps the imported instance
    summary = bake_dataset(config)
    assert summary["baked"] == [] and "drill_import_box_mm" in load_manifest(root)["instances"]


def test_bad_import_writes_nothing(baked, tmp_path):
    config, root, _ = baked
    good = tmp_path / "good.stl"
    trimesh.creation.box((0.05, 0.2, 0.1)).export(good)
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv nan 0 0.1\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n")
    before = _mtimes(root)
    with pytest.raises(DatasetError, match="nan.obj: 1 vertices have NaN"):
        import_files([good, bad], "drill", config)  # all files are checked before any is written
    assert _mtimes(root) == before
    assert not list(root.glob("drill/*good*")) and not list(root.glob("drill/.*"))


REAL = Path("/work/shared/data/real_meshes")


@pytest.mark.slow
@pytest.mark.skipif(not REAL.exists(), reason="real meshes not on this machine")
def test_real_meshes_import_and_bake(tmp_path, monkeypatch):
    """The three real meshes, as they are, through the CLI into a dataset that validates except
    for the grasp annotations they do not have yet (about a minute: CoACD on three meshes)."""
    monkeypatch.setenv("FCG_HOME", str(tmp_path))
    for category, path in (
        ("drill", "drills/4.obj"),
        ("mug", "mugs/1.obj"),
        ("spray_bottle", "spray_bottles/1.obj"),
    ):
        _ok(  # typer's standalone mode exits after each command
            [
                "dataset",
                "import",
                str(REAL / path),
                "--category",
                category,
                "--forward",
                "-y",
                "--name",
                "real",
            ]
        )
    root = tmp_path / "datasets" / "real"
    manifest, problems = validate(root)
    assert len(manifest["instances"]) == 3
    assert sorted(p.reason.split(":")[0] for p in problems) == ["no grasps.json"] * 3
    for entry in manifest["instances"].values():
        meta = json.loads((root / entry["path"] / "meta.json").read_text())
        assert meta["collision"]["volume_iou"] > 0.15
        assert check_batchable(load_collision(root / entry["path"] / "collision.npz"), 4, 16) == []


def _ok(argv):
    """Run the CLI in-process; typer's standalone mode exits, with 0 on success."""
    from fcg.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0


def test_cli_import_ls_show_validate(tmp_path, monkeypatch, capsys):
    from fcg.cli import main

    monkeypatch.setenv("FCG_HOME", str(tmp_path))
    source = tmp_path / "bottle.glb"
    body = trimesh.creation.cylinder(0.03, 0.2, sections=24)
    body.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # long axis on y
    body.export(source)
    fast = [
        "--set",
        "dataset.coacd.resolution=300",
        "--set",
        "dataset.coacd.mcts_iterations=10",
        "--set",
        "dataset.coacd.preprocess_resolution=20",
        "--set",
        "dataset.sdf.resolution=24",
    ]
    _ok(
        [
            "dataset",
            "import",
            str(source),
            "--category",
            "spray_bottle",
            "--up",
            "y",
            "--forward",
            "z",
            "--name",
            "mine",
            *fast,
        ]
    )
    folder = tmp_path / "datasets" / "mine" / "spray_bottle" / "spray_bottle_import_bottle"
    meta = json.loads((folder / "meta.json").read_text())
    np.testing.assert_allclose(meta["bbox_max"][2], 0.1, atol=1e-6)  # source y (the long axis) is now up
    _ok(["dataset", "ls", "mine"])
    assert "spray_bottle_import_bottle" in capsys.readouterr().out
    sheet = tmp_path / "sheet.png"
    _ok(["dataset", "show", "spray_bottle_import_bottle", "--name", "mine", "-o", str(sheet)])
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as info:
        main(["dataset", "show", "nope", "--name", "mine"])
    assert info.value.code == 2 and "no instance 'nope'" in capsys.readouterr().err


def test_corrupt_meta_is_rebaked(baked):
    config, root, _ = baked
    (root / "drill" / "drill_000" / "meta.json").write_text("{not json")
    assert any("meta.json" in p.reason for p in validate(root)[1])
    summary = bake_dataset(config)
    assert [b["id"] for b in summary["baked"]] == ["drill_000"]
    assert {p.instance for p in _others(validate(root)[1])} <= {"drill_import_box_mm"}  # it lacks grasps


def test_annotated_opening_on_an_import_is_used_by_the_next_bake(baked):
    """An annotation tool may add parts to an imported instance's meta.json; the bake re-bakes it."""
    from fcg.dataset_tools.bake import rebake_imported, refresh_manifest

    config, root, _ = baked
    folder = root / "drill" / "drill_import_box_mm"
    if not folder.exists():
        pytest.skip("needs the import test's instance")
    meta = json.loads((folder / "meta.json").read_text())
    meta["parts"] = {"handle_opening_center": [0.0, 0.0, 0.0]}
    (folder / "meta.json").write_text(json.dumps(meta))
    refresh_manifest(root)
    assert rebake_imported(config) == ["drill_import_box_mm"]
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["parts"]["handle_opening_center"] == [0.0, 0.0, 0.0]
    assert "handle_opening_center" in meta["collision"]["parts_inside_collision"]  # a solid box: covered
    assert rebake_imported(config) == []


def test_a_bake_for_another_palm_checks_the_grasps_with_it(baked, tmp_path, capsys):
    """The grasps depend on the robot they are checked with (``robot.palm_collision``): the bake
    keys and records the palm, and a run with another palm is warned; the contact caps (MJX only)
    leave a bake as it is."""
    from rich.console import Console

    from fcg.config import Config
    from fcg.dataset_tools.bake import generated_key
    from fcg.dataset_tools.manifest import grip_palms
    from fcg.train.trainer import warn_grip_palm

    config, root, _ = baked
    capped = Config().model_copy(update={"env": Config().env.model_copy(update={"max_contact_points": 24})})
    assert bake_dataset(config, run=capped)["baked"] == []
    assert grip_palms(root) == {"box"}
    slab = Config().model_copy(
        update={"robot": Config().robot.model_copy(update={"palm_collision": "capsules"})}
    )
    assert generated_key("drill", 0, "train", config, slab) != generated_key(
        "drill", 0, "train", config, Config()
    )
    slab_root = tmp_path / "slab"
    summary = bake_dataset(tiny_config(slab_root, instances_per_category=1), run=slab)
    assert [b["id"] for b in summary["baked"]] == ["drill_000"]
    meta = json.loads((slab_root / "drill" / "drill_000" / "meta.json").read_text())
    assert meta["grip"]["palm_collision"] == "capsules"
    assert grip_palms(slab_root) == {"capsules"}
    console = Console(record=True, width=300)
    warn_grip_palm(slab_root, "box", console)
    assert "checked with the capsules palm" in console.export_text()
    warn_grip_palm(slab_root, "capsules", console := Console(record=True))
    assert console.export_text() == ""


def test_cli_bake_prints_a_line_per_instance_into_a_log(tmp_path, monkeypatch, capsys):
    """Where the output is a file (a GPU call, CI), rich draws its bar only at the end: the bake
    prints a line per finished instance instead."""
    monkeypatch.setenv("FCG_HOME", str(tmp_path))
    fast = {
        "dataset.name": "one", "dataset.categories": "[drill]", "dataset.instances_per_category": 1,
        "dataset.train_per_category": 1, "dataset.coacd.resolution": 300,
        "dataset.coacd.mcts_iterations": 10, "dataset.coacd.preprocess_resolution": 20,
        "dataset.sdf.resolution": 24, "dataset.mjx_seeds": 0,
    }  # fmt: skip
    _ok(["dataset", "bake", *[a for k, v in fast.items() for a in ("--set", f"{k}={v}")]])
    out = capsys.readouterr().out
    assert "baked 0/1\n" in out and "baked 1/1: drill_000" in out and "baked 1, up to date 0" in out


def _write_package(root, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_import_closure_follows_absolute_relative_and_lazy_imports(tmp_path, monkeypatch):
    from fcg.utils.code_version import closure_hash, import_closure

    _write_package(
        tmp_path,
        {
            "clpkg/__init__.py": "",
            "clpkg/a.py": "import os\nfrom clpkg import b\nfrom .sub import d\ndef f():\n    from .c import g\n",
            "clpkg/b.py": "X = 1\n",
            "clpkg/c.py": "from clpkg.b import X\ng = X\n",
            "clpkg/sub/__init__.py": "",
            "clpkg/sub/d.py": "from ..b import X\n",
            "clpkg/unused.py": "from clpkg import a\n",
        },
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    expected = ["clpkg", "clpkg.a", "clpkg.b", "clpkg.c", "clpkg.sub", "clpkg.sub.d"]
    assert import_closure("clpkg.a", within="clpkg") == expected
    before = closure_hash("clpkg.a", within="clpkg")
    # the code version changes with a module the closure reaches lazily, not with one it never imports
    (tmp_path / "clpkg/unused.py").write_text("Y = 2\n")
    assert closure_hash("clpkg.a", within="clpkg") == before
    (tmp_path / "clpkg/c.py").write_text("from clpkg.b import X\ng = X + 1\n")
    assert closure_hash("clpkg.a", within="clpkg") != before


def test_the_mjx_checks_code_version_skips_clis_and_covers_the_physics():
    from fcg.dataset_tools.mjx_check import CODE
    from fcg.utils.code_version import import_closure

    closure = set(import_closure(*CODE))
    assert {"fcg.env.env", "fcg.env.rewards", "fcg.robot.scene", "fcg.robot.model", "fcg.config"} <= closure
    assert not closure & {"fcg.env.cli", "fcg.robot.cli", "fcg.robot.render", "fcg.train.trainer", "fcg.cli"}
