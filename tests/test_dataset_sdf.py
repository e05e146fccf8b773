"""SDF grid against analytic fields; sign on open meshes; speed; mass properties against closed forms."""

from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh
from fcg.dataset_tools.mass import mass_from_mesh, mass_from_sdf, mass_properties
from fcg.dataset_tools.sdf import compute_sdf, grid_for_bounds, load_sdf, save_sdf

RADIUS = 0.08
HALF = np.array([0.05, 0.03, 0.1])


def sphere_sdf(p):
    return np.linalg.norm(p, axis=-1) - RADIUS


def box_sdf(p):
    q = np.abs(p) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def _accuracy(grid, analytic):
    exact = analytic(grid.points())
    sign = float(np.mean(np.sign(grid.sdf) == np.sign(exact)))
    error = float(np.abs(grid.sdf - exact).max() / grid.voxel_size)
    return sign, error


def test_grid_layout():
    origin, voxel, shape = grid_for_bounds(np.array([-0.1, -0.05, 0]), np.array([0.1, 0.05, 0.4]), 40, 0.05)
    assert shape[2] == 40 and np.isclose(voxel, 0.5 / 40)
    assert shape == (24, 16, 40)
    np.testing.assert_allclose(origin[2], -0.05 + voxel / 2)  # the first voxel centre, half a voxel in
    np.testing.assert_allclose(origin + voxel * (np.array(shape) - 1) / 2, [0, 0, 0.2])  # centred on the box


@pytest.mark.parametrize(
    "mesh, analytic",
    [(trimesh.creation.icosphere(5, RADIUS), sphere_sdf), (trimesh.creation.box(2 * HALF), box_sdf)],
    ids=["sphere", "box"],
)
@pytest.mark.parametrize("resolution", [32, 64])
def test_sdf_matches_analytic(mesh, analytic, resolution):
    grid = compute_sdf(mesh, resolution, 0.03)
    assert grid.sdf.dtype == np.float32 and max(grid.sdf.shape) == resolution
    sign, error = _accuracy(grid, analytic)
    assert sign >= 0.999
    assert error < 1.0


def test_sign_on_open_mesh():
    """A sphere with 50 faces removed (a hole ~2 cm wide): winding numbers keep inside and outside."""
    mesh = trimesh.creation.icosphere(4, RADIUS)
    hole = mesh.triangles_center[:50].mean(axis=0)
    mesh.update_faces(np.arange(50, len(mesh.faces)))
    assert not mesh.is_watertight
    grid = compute_sdf(mesh, 48, 0.03)
    sign, _ = _accuracy(grid, sphere_sdf)
    assert sign >= 0.999
    points = grid.points()
    # away from the hole the open mesh has the sphere's distances (near it, the rim is nearer)
    far = (
        np.linalg.norm(points * RADIUS / np.linalg.norm(points, axis=-1, keepdims=True) - hole, axis=-1)
        > 0.04
    )
    assert np.abs(grid.sdf - sphere_sdf(points))[far].max() < grid.voxel_size


def test_two_pieces_and_save_roundtrip(tmp_path):
    a = trimesh.creation.box((0.04, 0.04, 0.04))
    b = trimesh.creation.box((0.04, 0.04, 0.04))
    b.apply_translation([0.12, 0, 0])
    grid = compute_sdf(trimesh.util.concatenate([a, b]), 48, 0.02)
    inside = grid.points()[grid.sdf < 0]
    assert (np.abs(inside[:, 0]) < 0.021).sum() > 0 and (np.abs(inside[:, 0] - 0.12) < 0.021).sum() > 0
    assert not (np.abs(inside[:, 0] - 0.06) < 0.03).any()  # the gap between them is outside
    save_sdf(tmp_path / "sdf.npz", grid)
    loaded = load_sdf(tmp_path / "sdf.npz")
    np.testing.assert_array_equal(loaded.sdf, grid.sdf)
    np.testing.assert_allclose(loaded.origin, grid.origin)
    assert loaded.voxel_size == grid.voxel_size


def test_speed_64_cubed_10k_faces():
    """docs/dataset.md: <= 2 s for a 64^3 grid of a 10k-face mesh on the 2-core CPU."""
    mesh = trimesh.creation.uv_sphere(RADIUS, count=[51, 51])
    assert 9000 < len(mesh.faces) < 11000
    compute_sdf(trimesh.creation.box((0.1, 0.1, 0.1)), 8, 0.01)  # warm imports
    # CPU time of this process (all its threads), not wall time: the machine is shared with other
    # jobs, and wall time measures their load (0.4 s CPU took 1.2 to 3 s wall at load 8).
    started = time.process_time()
    grid = compute_sdf(mesh, 64, (2 * RADIUS) / 62)  # padding chosen so the grid is 64^3
    elapsed = time.process_time() - started
    assert grid.sdf.shape == (64, 64, 64)
    assert elapsed <= 2.0, f"{elapsed:.2f} s"


def test_mass_of_an_offset_box():
    size = np.array([0.1, 0.06, 0.2])
    box = trimesh.creation.box(size)
    box.apply_translation([0.01, 0.02, -0.03])
    mass = size.prod()
    inertia = (
        mass
        / 12
        * np.diag([size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2])
    )
    exact = mass_from_mesh(box)
    assert exact.method == "mesh"
    np.testing.assert_allclose(exact.volume, mass, rtol=1e-9)
    np.testing.assert_allclose(exact.center_of_mass, [0.01, 0.02, -0.03], atol=1e-12)
    np.testing.assert_allclose(exact.inertia, inertia, rtol=1e-9, atol=1e-15)
    estimate = mass_from_sdf(compute_sdf(box, 64, 0.02))
    assert estimate.method == "sdf_occupancy"
    np.testing.assert_allclose(estimate.volume, mass, rtol=0.01)
    np.testing.assert_allclose(estimate.center_of_mass, [0.01, 0.02, -0.03], atol=1e-4)
    np.testing.assert_allclose(np.diag(estimate.inertia), np.diag(inertia), rtol=0.02)


def test_mass_properties_picks_the_method():
    sphere = trimesh.creation.icosphere(4, RADIUS)
    assert mass_properties(sphere, compute_sdf(sphere, 32, 0.02)).method == "mesh"
    open_sphere = trimesh.Trimesh(sphere.vertices, sphere.faces[20:], process=False)
    props = mass_properties(open_sphere, compute_sdf(open_sphere, 64, 0.02))
    assert props.method == "sdf_occupancy"
    np.testing.assert_allclose(props.volume, 4 / 3 * np.pi * RADIUS**3, rtol=0.03)
