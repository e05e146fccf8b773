"""Bugs the reliability work found in the foundation, each shown by a test that failed before the fix."""

from __future__ import annotations

import errno
import json
import os
import stat

import numpy as np
import pytest
import trimesh

from fcg.config import load_config
from fcg.dataset_tools import mesh_io
from fcg.dataset_tools.mass import mass_from_mesh, mass_properties, union_of_pieces
from fcg.errors import DatasetError, FcgError, OutputError
from fcg.runs import registry as registry_module
from fcg.runs.registry import Registry
from fcg.utils import atomic


def test_atomic_writes_get_umask_modes_not_0600(tmp_path):
    """tempfile made every config.yaml, meta.json and checkpoint 0600 and every instance folder 0700."""
    old = os.umask(0o022)
    try:
        atomic._UMASK = 0o022
        atomic.write_text(tmp_path / "f.txt", "x")
        with atomic.atomic_dir(tmp_path / "d") as tmp:
            (tmp / "a").write_text("1")
    finally:
        os.umask(old)
        atomic._UMASK = atomic._read_umask()
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o755


def test_disk_full_is_an_fcg_error_naming_the_target(tmp_path, monkeypatch):
    target = tmp_path / "ckpt.npz"
    atomic.write_bytes(target, b"old")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    with pytest.raises(OutputError) as err:
        atomic.write_bytes(target, b"new")
    monkeypatch.undo()
    assert isinstance(err.value, FcgError) and isinstance(err.value, OSError)
    assert err.value.errno == errno.ENOSPC
    assert str(target) in str(err.value) and "No space left" in str(err.value)
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["ckpt.npz"]


def test_errors_of_the_writing_code_are_not_relabelled(tmp_path):
    with pytest.raises(FileNotFoundError), atomic.atomic_open(tmp_path / "x", "w"):
        open(tmp_path / "missing")  # noqa: SIM115 - the error of the caller's own code


def test_run_creation_is_all_or_nothing(tmp_path, monkeypatch):
    """A crash between mkdir and meta.json used to leave a run folder `--resume` could not use."""
    real = registry_module.write_json

    def crash(path, obj):
        if path.name == "meta.json":
            raise KeyboardInterrupt("killed while creating the run")
        real(path, obj)

    monkeypatch.setattr(registry_module, "write_json", crash)
    with pytest.raises(KeyboardInterrupt):
        Registry(tmp_path / "runs").create(load_config("toy", []))
    assert list((tmp_path / "runs").iterdir()) == []
    monkeypatch.undo()
    run = Registry(tmp_path / "runs").create(load_config("toy", []), command=["fcg", "train"])
    assert sorted(p.name for p in run.path.iterdir()) == [
        "checkpoints",
        "config.yaml",
        "eval",
        "meta.json",
        "rollouts",
    ]
    assert json.loads(run.meta_path.read_text())["command_line"] == "fcg train"
    assert [p.name for p in (tmp_path / "runs").iterdir()] == [run.id]


def _crossed_boxes() -> trimesh.Trimesh:
    a = trimesh.creation.box((0.12, 0.06, 0.04))
    b = trimesh.creation.box((0.06, 0.12, 0.04))
    b.apply_translation((0.02, 0.0, 0.01))
    mesh = trimesh.util.concatenate([a, b])
    mesh.merge_vertices()
    return mesh


def test_overlapping_closed_pieces_are_not_counted_twice():
    """Two watertight boxes reaching into each other: the plain integrals said 576 cm^3."""
    mesh = _crossed_boxes()
    assert mesh.is_watertight and mesh.volume == pytest.approx(576e-6)
    props = mass_properties(mesh, grid=None)  # the exact path: the grid is not needed
    # union by hand: 288 + 288 - overlap 6 x 6 x 3 cm = 468 cm^3; centre (288 cB - 108 cO) / 468
    assert props.method == "mesh" and props.volume == pytest.approx(468e-6, rel=1e-5)
    np.testing.assert_allclose(props.center_of_mass, [0.02 * 180 / 468, 0.0, 0.005], atol=1e-7)
    single = trimesh.creation.box((0.1, 0.05, 0.02))
    assert union_of_pieces(single) is single
    assert mass_from_mesh(single).volume == pytest.approx(1e-4)


def test_importer_refuses_meshes_above_its_face_limit(tmp_path, monkeypatch):
    path = tmp_path / "box.obj"
    trimesh.creation.box((0.1, 0.05, 0.02)).export(path)
    monkeypatch.setattr(mesh_io, "MAX_FACES", 11)
    with pytest.raises(DatasetError, match=r"box.obj: 12 triangles, more than the importer takes \(11\)"):
        mesh_io.import_mesh(path)


def test_mesh_with_flipped_faces_imports(tmp_path):
    """fix_winding needs networkx, which was no dependency: a flipped face crashed the import."""
    box = trimesh.creation.box((0.12, 0.06, 0.04))
    faces = np.asarray(box.faces).copy()
    faces[[0, 5]] = faces[[0, 5]][:, ::-1]
    path = tmp_path / "flipped.obj"
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    imported = mesh_io.import_mesh(path)
    assert imported.mesh.is_winding_consistent and imported.mesh.volume == pytest.approx(0.12 * 0.06 * 0.04)
