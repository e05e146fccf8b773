"""The bad-input corpus (tests/data/bad/) through the real CLI: one line naming the file and the
problem, exit code 2, and the dataset or run folder byte-for-byte unchanged.

The corpus is written by tests/reliability/make_bad_corpus.py (configs by hand); the 2M-face mesh,
the truncated and unknown-schema MCAP files are built here in tmp_path.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "data" / "bad"
FCG = str(ROOT / ".venv" / "bin" / "fcg")
sys.path.insert(0, str(Path(__file__).parent / "reliability"))
from make_bad_corpus import GOOD_CONSTRAINT, GOOD_EXPLICIT, big_mesh  # noqa: E402

FAST_BAKE = [
    "--set", "dataset.coacd.resolution=300", "--set", "dataset.coacd.mcts_iterations=10",
    "--set", "dataset.coacd.mcts_nodes=5", "--set", "dataset.coacd.mcts_max_depth=1",
    "--set", "dataset.coacd.preprocess_resolution=20", "--set", "dataset.sdf.resolution=24",
]  # fmt: skip


def cases(names, fast: int) -> list:
    """All names as parameters; those after the first ``fast`` (sorted) run only with ``-m slow``
    (each is a CLI subprocess of 1-2 s on this machine)."""
    names = sorted(names)
    return [pytest.param(n, marks=() if i < fast else pytest.mark.slow) for i, n in enumerate(names)]


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under ``folder`` (hidden temp files included) with the sha256 of files."""
    if not folder.exists():
        return {}
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
    return out


def fcg(*args: str, home: Path, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "FCG_HOME": str(home), "COLUMNS": "400", "JAX_PLATFORMS": "cpu"}
    return subprocess.run(
        [FCG, *args], capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd or home
    )


def assert_refused(res: subprocess.CompletedProcess, names: str, problem: str) -> str:
    """Exit code 2 and exactly one stderr line ``error: ...`` naming ``names`` and ``problem``."""
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 2, (res.returncode, res.stdout[-2000:], res.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert names in lines[0], lines[0]
    assert problem.lower() in lines[0].lower(), lines[0]
    assert "Traceback" not in res.stdout + res.stderr
    return lines[0]


# --------------------------------------------------------------------------- meshes

MESH_CASES = {
    "empty.obj": "empty file",
    "garbage.stl": "no triangles",
    "garbage.ply": "not a readable PLY",
    "one_triangle.obj": "only 1 usable triangles",
    "only_vertices.obj": "no triangles",
    "nan_coordinates.obj": "NaN or infinite",
    "huge_coordinates.obj": "no hand-held object",
    "tiny_cube.obj": "no hand-held object",
    "flat_zero_volume.obj": "zero volume",
    "bad_index.obj": "not a readable OBJ",
    "wrong_suffix.txt": "unsupported format",
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A one-instance dataset (the millimetre box, imported: the handled case) with a valid grasp."""
    home = tmp_path_factory.mktemp("home")
    res = fcg("dataset", "import", str(BAD / "meshes" / "millimetre_box.obj"), "--category", "drill",
              "--name", "d", *FAST_BAKE, home=home)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "read as mm and scaled by 0.001" in " ".join(res.stderr.split())  # handled: warned, scaled
    root = home / "datasets" / "d"
    instance = root / "drill" / "drill_import_millimetre_box"
    meta = json.loads((instance / "meta.json").read_text())
    assert np.allclose(np.subtract(meta["bbox_max"], meta["bbox_min"]), [0.12, 0.06, 0.04], atol=1e-6)
    from fcg.dataset_tools.bake import refresh_manifest

    (instance / "grasps.json").write_text(
        json.dumps({"explicit": GOOD_EXPLICIT, "constraint": GOOD_CONSTRAINT})
    )
    refresh_manifest(root)
    ok = fcg("dataset", "validate", str(root), home=home)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    return home, root, instance


@pytest.mark.parametrize("name", cases(MESH_CASES, fast=4))
def test_bad_mesh_import_is_refused_and_writes_nothing(name, dataset):
    home, root, _ = dataset
    before = snapshot(home / "datasets")
    res = fcg("dataset", "import", str(BAD / "meshes" / name), "--category", "drill", "--name", "d",
              *FAST_BAKE, home=home)  # fmt: skip
    assert_refused(res, name, MESH_CASES[name])
    assert snapshot(home / "datasets") == before


@pytest.mark.slow  # two bakes, ~10 s each
@pytest.mark.parametrize(
    "name, warning, volume_cm3, method",
    [
        ("self_intersecting.obj", None, 468.0, "mesh"),
        ("open_box.obj", "not watertight", None, "sdf_occupancy"),
    ],
)
def test_handled_meshes_import_with_the_right_volume(name, warning, volume_cm3, method, tmp_path):
    res = fcg("dataset", "import", str(BAD / "meshes" / name), "--category", "drill", "--name", "h",
              *FAST_BAKE, home=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (warning or "warning") in res.stderr if warning else "warning" not in res.stderr
    meta_path = next((tmp_path / "datasets" / "h" / "drill").glob("*/meta.json"))
    mass = json.loads(meta_path.read_text())["mass"]
    assert mass["method"] == method
    if volume_cm3 is not None:  # crossed boxes: 288 + 288 - 108 overlap
        assert mass["volume"] * 1e6 == pytest.approx(volume_cm3, rel=1e-4)


def test_one_bad_file_among_good_ones_writes_nothing(dataset):
    home, _, _ = dataset
    before = snapshot(home / "datasets")
    res = fcg("dataset", "import", str(BAD / "meshes" / "millimetre_box.obj"), str(BAD / "meshes" / "one_triangle.obj"),
              "--category", "mug", "--name", "d", *FAST_BAKE, home=home)  # fmt: skip
    assert_refused(res, "one_triangle.obj", "usable triangles")
    assert snapshot(home / "datasets") == before


@pytest.mark.slow  # 20 s: writing and reading a 100 MB STL
def test_two_million_faces_are_refused_before_any_work(tmp_path):
    mesh = big_mesh(2_000_000)
    assert len(mesh.faces) == 2_000_000
    path = tmp_path / "dense.stl"
    mesh.export(path)
    home = tmp_path / "home"
    home.mkdir()
    res = fcg("dataset", "import", str(path), "--category", "drill", "--name", "d", *FAST_BAKE, home=home)
    assert_refused(res, "dense.stl", "2000000 triangles")
    assert snapshot(home / "datasets") == {}


# --------------------------------------------------------------------------- grasps

GRASP_CASES = {
    "missing_field.json": "missing field(s) joints",
    "zero_norm_quaternion.json": "zero norm",
    "target_far_outside.json": "outside",
    "wrong_length.json": "expected 5 numbers",
    "not_numbers.json": "must be a number",
    "nan_value.json": "non-finite",
    "unknown_key.json": "unknown key",
    "empty_object.json": "no grasp",
    "list_not_object.json": "expected",
    "not_json.json": "not valid JSON",
    "not_utf8.json": "not UTF-8",
}


@pytest.mark.parametrize("name", cases(GRASP_CASES, fast=3))
def test_bad_grasps_fail_validation_naming_the_file(name, dataset, tmp_path):
    _, root, instance = dataset
    copy = tmp_path / "d"
    shutil.copytree(root, copy)
    shutil.copy(BAD / "grasps" / name, copy / instance.relative_to(root) / "grasps.json")
    before = snapshot(copy)
    res = fcg("dataset", "validate", str(copy), home=tmp_path)
    line = assert_refused(res, "grasps.json", GRASP_CASES[name])
    assert "drill_import_millimetre_box" in line
    assert snapshot(copy) == before


# --------------------------------------------------------------------------- run folders

RUN_CASES = {
    "missing_config": ("config.yaml", "missing"),
    "corrupt_meta": ("meta.json", "corrupt JSON"),
    "bad_config": ("config.yaml", "num_envs"),
}


def _run_copy(case: str, tmp_path: Path) -> Path:
    src = next((BAD / "runs" / case).iterdir())
    dst = tmp_path / "runs" / src.name
    shutil.copytree(src, dst)
    (dst / "checkpoints").mkdir(exist_ok=True)  # git keeps no empty folders
    return dst


@pytest.mark.parametrize("case", sorted(RUN_CASES))
def test_bad_run_folder_refuses_resume_and_stays_unchanged(case, tmp_path):
    run = _run_copy(case, tmp_path)
    before = snapshot(run)
    res = fcg("train", "--resume", str(run), home=tmp_path)
    assert_refused(res, RUN_CASES[case][0], RUN_CASES[case][1])
    assert snapshot(run) == before
    ls = fcg("runs", "ls", "--root", str(run.parent), home=tmp_path)
    assert ls.returncode == 0 and run.name in ls.stdout  # listed (as broken where meta is), never a crash


def test_corrupt_checkpoint_refuses_resume_naming_the_file(tmp_path):
    run = _run_copy("corrupt_checkpoint", tmp_path)
    checkpoint = run / "checkpoints" / "ckpt-000000001024.npz"
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    res = fcg("train", "--resume", str(run), home=tmp_path)
    assert_refused(res, "ckpt-000000001024.npz", "corrupt or partial checkpoint")
    assert hashlib.sha256(checkpoint.read_bytes()).hexdigest() == digest
    assert json.loads((run / "meta.json").read_text())["status"] == "failed"  # the truth, not 'running'
    assert (run / "config.yaml").read_bytes() == next(
        (BAD / "runs" / "corrupt_checkpoint").iterdir()
    ).joinpath("config.yaml").read_bytes()


def test_resume_of_a_live_run_is_refused(tmp_path):
    run = _run_copy("corrupt_checkpoint", tmp_path)
    meta = json.loads((run / "meta.json").read_text())
    import socket

    meta.update(status="running", pid=os.getpid(), host=socket.gethostname())  # this test process: alive
    (run / "meta.json").write_text(json.dumps(meta))
    before = snapshot(run)
    res = fcg("train", "--resume", str(run), home=tmp_path)
    assert_refused(res, run.name, "still running")
    assert snapshot(run) == before


# --------------------------------------------------------------------------- configs


@pytest.mark.parametrize("name", cases([p.name for p in (BAD / "configs").glob("*.yaml")], fast=2))
def test_bad_config_refused_before_a_run_folder_exists(name, tmp_path):
    path = BAD / "configs" / name
    res = fcg(
        "train", "--preset", "toy", "--config", str(path), "--root", str(tmp_path / "runs"), home=tmp_path
    )
    assert_refused(res, path.name, "")
    assert not (tmp_path / "runs").exists()


# --------------------------------------------------------------------------- MCAP


def _recording(path: Path) -> Path:
    """A valid recording (scene only, no episodes) written by the project's recorder."""
    import mujoco

    from fcg.record import EpisodeWriter

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body name='b'><freejoint/><geom size='0.05'/></body>"
        "<site name='hand'/></worldbody></mujoco>"
    )
    meta = {"run_id": "r", "checkpoint": "c", "dataset_hash": "h", "object_instance": "mug_000", "seed": 0}
    EpisodeWriter(path, model, meta).close()
    return path


def _unknown_schema(path: Path) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="", library="someone-else")
        sid = writer.register_schema("acme.Telemetry", "jsonschema", b"{}")
        channel = writer.register_channel("/telemetry", "json", sid)
        writer.add_message(channel, log_time=0, publish_time=0, data=b"{}")
        writer.finish()
    return path


MCAP_CASES = {
    "wrong_magic.mcap": "bad magic",
    "empty.mcap": "unreadable before its metadata",
    "only_magic.mcap": "unreadable before its metadata",
}


@pytest.mark.parametrize("name", sorted(MCAP_CASES))
def test_bad_mcap_refused_by_the_viewer(name, tmp_path):
    res = fcg("view", str(BAD / "mcap" / name), "--port", "0", home=tmp_path, timeout=60)
    assert_refused(res, name, MCAP_CASES[name])


def test_unknown_schema_and_cut_recordings(tmp_path):
    from fcg.errors import RecordingError
    from fcg.record import read_recording

    res = fcg("view", str(_unknown_schema(tmp_path / "other.mcap")), "--port", "0", home=tmp_path, timeout=60)
    assert_refused(res, "other.mcap", "unknown schema 'acme.Telemetry'")
    good = _recording(tmp_path / "good.mcap")
    assert not read_recording(good).truncated
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:40])  # cut inside the header records
    res = fcg("view", str(cut), "--port", "0", home=tmp_path, timeout=60)
    assert_refused(res, "cut.mcap", "unreadable")
    for keep in range(0, len(data) - 1, max(1, len(data) // 40)):  # every cut either reads or says why
        cut.write_bytes(data[:keep])
        try:
            read_recording(cut)
        except RecordingError as exc:
            assert "cut.mcap" in str(exc)
