"""Importer: real messy meshes import as they are; bad files fail with the file named, nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from fcg.dataset_tools.mesh_io import axes_rotation, choose_scale, import_mesh
from fcg.errors import DatasetError

REAL = Path("/work/shared/data/real_meshes")
REAL_MESHES = {
    "drill": REAL / "drills/4.obj",
    "mug": REAL / "mugs/1.obj",
    "spray_bottle": REAL / "spray_bottles/1.obj",
}
needs_real = pytest.mark.skipif(not REAL.exists(), reason="real meshes not on this machine")


def _box_file(tmp_path: Path, name: str, extents=(0.05, 0.08, 0.2), transform=None) -> Path:
    mesh = trimesh.creation.box(extents)
    if transform is not None:
        mesh.apply_transform(transform)
    path = tmp_path / name
    mesh.export(path)
    return path


def test_axes_rotation_maps_forward_to_x_and_up_to_z():
    r = axes_rotation(up="z", forward="-y")
    np.testing.assert_allclose(r @ [0, -1, 0], [1, 0, 0])
    np.testing.assert_allclose(r @ [0, 0, 1], [0, 0, 1])
    assert np.isclose(np.linalg.det(r), 1.0)
    r = axes_rotation(up="y", forward="z")
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1])
    np.testing.assert_allclose(r @ [0, 0, 1], [1, 0, 0])
    with pytest.raises(DatasetError, match="different axes"):
        axes_rotation(up="y", forward="-y")
    with pytest.raises(DatasetError, match="--up 'w'"):
        axes_rotation(up="w")


def test_unit_detection():
    assert choose_scale(0.25, "auto", Path("a.obj")) == (1.0, None)
    factor, note = choose_scale(250.0, "auto", Path("a.obj"))
    assert factor == 0.001 and "mm" in note and "a.obj" in note
    assert choose_scale(25.0, "auto", Path("a.obj"))[0] == 0.01  # cm
    with pytest.raises(DatasetError, match="a.obj: longest side is 1e\\+06"):
        choose_scale(1e6, "auto", Path("a.obj"))
    with pytest.raises(DatasetError, match="--scale"):
        choose_scale(0.25, "-1", Path("a.obj"))


@pytest.mark.parametrize("suffix", ["obj", "stl", "ply", "glb"])
def test_formats_and_frame(tmp_path, suffix):
    """A box 5 x 8 x 20 cm offset from the origin, long axis on source y: lands centred, long on x."""
    transform = trimesh.transformations.translation_matrix([0.3, -0.2, 0.1])
    path = _box_file(tmp_path, f"box.{suffix}", extents=(0.05, 0.2, 0.08), transform=transform)
    before = path.read_bytes()
    result = import_mesh(path, up="z", forward="y")
    np.testing.assert_allclose(result.mesh.extents, [0.2, 0.05, 0.08], atol=1e-6)
    np.testing.assert_allclose(result.mesh.bounds.mean(axis=0), 0, atol=1e-9)
    assert result.report["watertight"] and result.mesh.volume > 0
    assert path.read_bytes() == before  # source untouched


def test_millimetre_file_is_scaled_with_a_warning(tmp_path):
    path = _box_file(tmp_path, "drill_mm.stl", extents=(80, 250, 240))
    result = import_mesh(path)
    assert result.report["scale"] == 0.001
    np.testing.assert_allclose(sorted(result.mesh.extents), [0.08, 0.24, 0.25], atol=1e-6)
    assert any("drill_mm.stl" in w and "mm" in w for w in result.warnings)


def test_textured_obj_with_missing_texture_and_split_seams(tmp_path):
    """UV seams duplicate vertices (each face its own corners): merging must reconnect the solid."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    lines = ["mtllib gone.mtl", "usemtl painted"]
    for k, face in enumerate(box.faces):
        for corner in box.vertices[face]:
            lines.append("v {} {} {}".format(*corner))
            lines.append("vt 0.5 0.5")
        lines.append(f"f {3 * k + 1}/{3 * k + 1} {3 * k + 2}/{3 * k + 2} {3 * k + 3}/{3 * k + 3}")
    path = tmp_path / "seams.obj"
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "gone.mtl").write_text("newmtl painted\nmap_Kd missing_texture.png\n")
    result = import_mesh(path)
    assert result.report["pieces_before_merge"] == 12
    assert result.report["pieces"] == 1 and result.report["watertight"]
    assert np.isclose(result.mesh.volume, 1e-3)


BAD_FILES = {
    "empty.obj": (b"", "empty file"),
    "garbage.stl": (bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8)), "garbage.stl"),
    "garbage.obj": (bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8)), "no triangles"),
    "one_triangle.obj": (b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n", "only 1 usable triangles"),
    "nan.obj": (b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv nan 0 0.1\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n", "NaN"),
    "flat.obj": (
        b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nv 0.05 0.05 0\nf 1 2 5\nf 2 4 5\nf 4 3 5\nf 3 1 5\n",
        "zero volume",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_name_the_file_and_the_problem(tmp_path, name):
    data, expected = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DatasetError) as info:
        import_mesh(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


def test_open_sheet_is_refused(tmp_path):
    sheet = trimesh.creation.box((0.1, 0.1, 0.1))
    sheet.update_faces(sheet.face_normals[:, 2] > 0.5)  # only the top face: encloses nothing
    sheet = trimesh.Trimesh(np.vstack([sheet.vertices, [[0, 0, 0.02]]]), sheet.faces, process=False)
    path = tmp_path / "sheet.ply"
    sheet.export(path)
    with pytest.raises(DatasetError, match="sheet.ply"):
        import_mesh(path)


def test_unsupported_and_missing(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        import_mesh(tmp_path / "nothing.obj")
    (tmp_path / "x.fbx").write_bytes(b"abc")
    with pytest.raises(DatasetError, match="unsupported format"):
        import_mesh(tmp_path / "x.fbx")


@needs_real
@pytest.mark.parametrize("category", sorted(REAL_MESHES))
def test_real_meshes_import_without_repair(category):
    """OBJ in metres, z up, long axis on y, tool tip / handle side at -y (looked at: docs/dataset.md)."""
    path = REAL_MESHES[category]
    result = import_mesh(path, up="z", forward="-y")
    report = result.report
    assert report["pieces_before_merge"] > 1 and report["pieces"] == 1  # UV-seam pieces reconnected
    assert report["scale"] == 1.0
    extents = result.mesh.extents
    assert extents[0] > extents[1]  # the long horizontal axis became x
    assert 0.1 < extents.max() < 0.3
    from fcg.dataset_tools.mesh_io import enclosed_volume

    assert enclosed_volume(result.mesh) > 1e-4  # a solid, not a shell: > 100 cm^3
