"""The batchable hull form: K hulls x V vertices, all extreme, 2V-4 faces, no 4 coplanar; fidelity."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from fcg.config import CoacdConfig
from fcg.dataset_tools.collision import (
    batchable_hulls,
    check_batchable,
    fidelity,
    flat_faces,
    general_position_margin,
    max_volume_indices,
    merge_to,
    open_pieces,
    opening_points,
    resting_planes,
    split_hull,
    to_fixed_vertices,
)
from fcg.dataset_tools.decompose import cache_key, decompose
from fcg.errors import DatasetError


def _cube(centre, size=0.04):
    return trimesh.creation.box((size, size, size)).vertices + np.asarray(centre)


def _mug_like() -> trimesh.Trimesh:
    """A cup (cylinder minus a smaller one from the top) with a box handle with a through hole."""
    body = trimesh.creation.cylinder(0.045, 0.12, sections=32)
    cavity = trimesh.creation.cylinder(0.038, 0.12, sections=32)
    cavity.apply_translation([0, 0, 0.01])
    handle = trimesh.creation.box((0.03, 0.012, 0.08))
    handle.apply_translation([-0.055, 0, 0])
    hole = trimesh.creation.box((0.016, 0.03, 0.05))
    hole.apply_translation([-0.055, 0, 0])
    return body.difference(cavity).union(handle.difference(hole))


def test_cube_with_8_vertices_becomes_16_in_general_position():
    """A cube has 6 coplanar quadruples: augmenting and jittering must break every one."""
    points = to_fixed_vertices(_cube([0, 0, 0]), 16)
    assert points.shape == (16, 3) and points.dtype == np.float32
    n_vertices, n_faces, margin = general_position_margin(points.astype(np.float64))
    assert (n_vertices, n_faces) == (16, 28) and margin > 0
    assert ConvexHull(points).volume == pytest.approx(0.04**3, rel=0.05)


def test_dense_hull_reduced_by_maximum_volume():
    sphere = trimesh.creation.icosphere(3, 0.05).vertices  # 642 extreme points
    points = to_fixed_vertices(sphere, 12)
    assert check_batchable(points[None], 1, 12) == []
    subset = sphere[max_volume_indices(sphere, 12)]
    pairwise = np.linalg.norm(subset[:, None] - subset[None], axis=-1) + np.eye(12)
    assert pairwise.min() > 0.03  # spread over the sphere, not clustered
    # the regular icosahedron (0.5512 r^3) is the largest 12-vertex polytope in a sphere
    assert ConvexHull(subset).volume > 0.95 * 0.5512 * 0.05**3


def test_maximum_volume_keeps_the_corners_not_a_face_point():
    cube = _cube([0, 0, 0])
    with_face_points = np.vstack([cube, [[0, 0, 0.02], [0.02, 0.005, 0.0]]])
    subset = with_face_points[max_volume_indices(with_face_points, 8)]
    assert sorted(map(tuple, np.round(subset, 6))) == sorted(map(tuple, np.round(cube, 6)))


def test_flat_faces_of_a_box():
    faces = flat_faces(trimesh.creation.box((0.04, 0.06, 0.1)).vertices)
    assert [len(face) for _, face in faces] == [4] * 6
    assert np.allclose(np.abs(faces[0][0][:3]), [1, 0, 0])  # the largest: 0.06 x 0.1


def test_resting_planes_exclude_a_face_the_object_tips_off():
    """A leaning slab whose top is sheared past its base cannot rest on that base."""
    slab = trimesh.creation.box((0.02, 0.05, 0.2)).vertices
    slab[:, 0] += np.where(slab[:, 2] > 0, 0.06, 0.0)  # top shifted 6 cm: centre 3 cm off a 2 cm base
    normals = resting_planes([slab])[:, :3]
    assert not np.isclose(normals @ [0, 0, -1], 1, atol=1e-6).any()
    assert np.isclose(normals @ [0, -1, 0], 1, atol=1e-6).any()  # it lies on its broad side


def test_a_bottle_hull_keeps_its_base():
    """A bottle-like hull (flat base with a rounded edge, dense shoulder) keeps a base to stand on;
    the wider rings just above the base would give more volume, a single point of the base."""
    ring = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    circle = np.stack([np.cos(ring), np.sin(ring), np.zeros_like(ring)], 1)
    base = [circle * [r, r, 0] + [0, 0, z] for r, z in ((0.032, 0.0), (0.037, 0.004), (0.04, 0.01))]
    dome = trimesh.creation.icosphere(3, 0.04).vertices
    dome = dome[dome[:, 2] > 0] * [1, 1, 2.5] + [0, 0, 0.1]
    side = np.vstack([circle * [0.04, 0.04, 0] + [0, 0, 0.1 * t] for t in np.linspace(0.2, 1, 10)])
    points = np.vstack([*base, side, dome])
    hull = to_fixed_vertices(points, 16, planes=resting_planes([points]))
    lowest = hull[hull[:, 2] < hull[:, 2].min() + 0.002]
    assert len(lowest) >= 5
    # support polygon (area in 2-D): most of the base disc; a farthest-point or volume-only choice keeps 1 point
    assert ConvexHull(lowest[:, :2]).volume > 0.75 * np.pi * 0.032**2
    volume_only = points[max_volume_indices(points, 16)]
    assert len(volume_only[volume_only[:, 2] < 0.002]) < 3  # the case this guards against
    assert ConvexHull(hull).volume > 0.9 * ConvexHull(volume_only).volume  # at little cost in volume


def test_merge_takes_the_cheapest_pair():
    """Two touching cubes merge (no added volume) before a far one joins."""
    hulls = [_cube([0, 0, 0]), _cube([0.04, 0, 0]), _cube([0.3, 0, 0])]
    merged = merge_to(hulls, 2)
    extents = sorted(float(np.ptp(h[:, 0])) for h in merged)
    np.testing.assert_allclose(extents, [0.04, 0.08], atol=1e-9)


def test_merge_leaves_an_opening_point_free_while_it_can():
    """A ring of 4 bars around a hole plus a block: the cheapest merges close the ring's hole; with
    the hole's centre as an opening point the block is merged into a bar instead."""
    bars = [
        trimesh.creation.box((0.1, 0.02, 0.02)).vertices + [0, 0.04, 0],
        trimesh.creation.box((0.1, 0.02, 0.02)).vertices + [0, -0.04, 0],
        trimesh.creation.box((0.02, 0.06, 0.02)).vertices + [0.04, 0, 0],
        trimesh.creation.box((0.02, 0.06, 0.02)).vertices + [-0.04, 0, 0],
        trimesh.creation.box((0.05, 0.05, 0.05)).vertices + [0.12, 0, 0],
    ]
    hole = np.zeros((1, 3))
    from fcg.dataset_tools.collision import inside_hulls

    assert inside_hulls(hole, merge_to(bars, 4))[0]
    kept = merge_to(bars, 4, opening=hole)
    assert not inside_hulls(hole, kept)[0]
    # when every merge covers it, the merge still happens (the count is a hard requirement)
    assert len(merge_to(bars[:4], 1, opening=hole)) == 1
    # priced: the point is covered when it costs less than the extra volume of keeping it free
    # (the merges here add 5e-5 to 3e-4 m^3), kept free when it costs more
    assert inside_hulls(hole, merge_to(bars, 4, opening=hole, point_volume=1e-6))[0]
    assert not inside_hulls(hole, merge_to(bars, 4, opening=hole, point_volume=1e-3))[0]


def _box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(hi - lo).apply_translation((hi + lo) / 2)


def _d_handle_object():
    """A block (6 x 6 x 10 cm) with a D handle at -x: two arms and a bar (1.2 cm thick, 1.6 cm
    wide) round a 2.8 x 6 cm hole centred at (-4.4, 0, 0) cm. Returns the mesh, its parts (body,
    upper arm, bar, lower arm) and the hole's centre."""
    parts = [
        _box([-0.03, -0.03, -0.05], [0.03, 0.03, 0.05]),
        _box([-0.07, -0.008, 0.03], [-0.025, 0.008, 0.042]),
        _box([-0.07, -0.008, -0.042], [-0.058, 0.008, 0.042]),
        _box([-0.07, -0.008, -0.042], [-0.025, 0.008, -0.03]),
    ]
    return trimesh.boolean.union(parts), parts, np.array([[-0.044, 0.0, 0.0]])


def _covered_fraction(hulls, points) -> float:
    from fcg.dataset_tools.collision import inside_hulls

    return float(inside_hulls(points, np.asarray(hulls)).mean())


def test_opening_points_are_free_in_sight_and_within_the_hull():
    """The hole of a D handle and the space beside it: outside the mesh, inside its convex hull,
    nothing behind the block (out of sight of the keep-out point), the keep-out point itself."""
    from fcg.dataset_tools.collision import inside_mesh

    mesh, _, centre = _d_handle_object()
    points = opening_points(mesh, centre, cells=24)
    assert np.array_equal(points[0], centre[0]) and len(points) > 100
    assert not inside_mesh(points, mesh).any()
    equations = ConvexHull(mesh.vertices).equations
    assert (points @ equations[:, :3].T + equations[:, 3] <= 1e-9).all()
    assert (points[:, 0] < -0.03).all()  # the body's far side (x > -3 cm) is behind the block
    in_hole = (np.abs(points[:, 1]) < 0.008) & (np.abs(points[:, 2]) < 0.03)
    assert in_hole.sum() > 10 and (points[in_hole, 0] > -0.058).all()
    assert len(opening_points(mesh, np.zeros((0, 3)))) == 0


def test_opening_points_do_not_see_through_a_wall_into_a_cavity():
    mug = _mug_like()
    points = opening_points(mug, np.array([[-0.055, 0.0, 0.0]]), cells=32)
    assert len(points) > 20
    assert not (np.linalg.norm(points[:, :2], axis=1) < 0.038).any()  # nothing inside the cup


@pytest.mark.parametrize("shape", ["one piece", "two L pieces"])
def test_a_d_handle_keeps_its_hole_open_at_four_hulls(shape):
    """CoACD-like pieces whose hulls fill the hole (the whole handle in one, or an upper and a
    lower L of arm + half bar) are cut and merged so that the hole stays free at K = 4 (body,
    arms, bar), while the hulls still cover the object."""
    mesh, (body, upper, bar, lower), centre = _d_handle_object()
    if shape == "one piece":
        handle = [np.vstack([upper.vertices, bar.vertices, lower.vertices])]
    else:
        top, bottom = bar.vertices.copy(), bar.vertices.copy()
        top[:, 2], bottom[:, 2] = np.maximum(top[:, 2], 0.0), np.minimum(bottom[:, 2], 0.0)
        handle = [np.vstack([upper.vertices, top]), np.vstack([lower.vertices, bottom])]
    raw = [body.vertices] + handle
    opening = opening_points(mesh, centre)
    assert _covered_fraction(batchable_hulls(raw, 4, 16), opening) > 0.1  # what the rule is for
    hulls = batchable_hulls(raw, 4, 16, keep_out=centre, mesh=mesh)
    assert check_batchable(hulls, 4, 16) == []
    assert _covered_fraction(hulls, opening) < 0.02  # measured 0.6-1 %: within 5 mm of the walls
    core = (np.abs(opening[:, 0] + 0.044) < 0.008) & (np.abs(opening[:, 2]) < 0.024)  # 6 mm off the walls
    assert core.sum() > 50 and _covered_fraction(hulls, opening[core]) == 0.0
    report = fidelity(mesh, hulls, samples=50_000)
    assert report["volume_iou"] > 0.95 and report["mesh_to_hulls_p95_m"] < 3e-3  # measured 0.97, 2.2 mm


def test_pieces_clear_of_the_opening_are_kept_as_they_are():
    mesh, (body, upper, bar, lower), centre = _d_handle_object()
    opening = opening_points(mesh, centre, cells=24)
    raw = [body.vertices, upper.vertices, bar.vertices, lower.vertices]
    out = open_pieces(raw, opening, mesh, cells=24)
    assert len(out) == 4 and all(a is b or np.array_equal(a, b) for a, b in zip(out, raw, strict=True))


def test_a_keep_out_point_in_a_convex_solid_opens_nothing():
    """A box has no free space inside its hull: only the point itself, which the box keeps covering."""
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    centre = np.zeros((1, 3))
    np.testing.assert_array_equal(opening_points(box, centre), centre)
    raw = [box.vertices]
    np.testing.assert_array_equal(
        batchable_hulls(raw, 2, 16, keep_out=centre, mesh=box), batchable_hulls(raw, 2, 16)
    )


def test_without_keep_out_points_the_hulls_ignore_the_mesh():
    """Objects without a functional opening get exactly the hulls they got before the rule."""
    mesh, (body, upper, bar, lower), _ = _d_handle_object()
    raw = [body.vertices, np.vstack([upper.vertices, bar.vertices, lower.vertices])]
    plain = batchable_hulls(raw, 4, 16)
    assert np.array_equal(batchable_hulls(raw, 4, 16, keep_out=np.zeros((0, 3)), mesh=mesh), plain)
    with pytest.raises(ValueError, match="need the mesh"):
        batchable_hulls(raw, 4, 16, keep_out=np.zeros((1, 3)))


def test_split_through_the_centroid_across_the_longest_axis():
    box = trimesh.creation.box((0.2, 0.04, 0.06)).vertices
    a, b = split_hull(box)
    for half in (a, b):
        assert np.ptp(half[:, 0]) == pytest.approx(0.1)
        assert ConvexHull(half).volume == pytest.approx(0.2 * 0.04 * 0.06 / 2)


@pytest.mark.parametrize("count", [1, 3, 4, 7])
@pytest.mark.parametrize("vertices", [8, 16, 32])
def test_any_hull_count_to_the_fixed_form(count, vertices):
    rng = np.random.default_rng(count)
    hulls = [
        rng.normal(size=(int(rng.integers(5, 200)), 3)) * 0.03 + rng.uniform(-0.1, 0.1, 3)
        for _ in range(count)
    ]
    out = batchable_hulls(hulls, 4, vertices)
    assert out.shape == (4, vertices, 3) and out.dtype == np.float32
    assert check_batchable(out, 4, vertices) == []


def test_check_batchable_catches_bad_hulls():
    good = batchable_hulls([_cube([0, 0, 0]), _cube([0.1, 0, 0])], 2, 8)
    assert check_batchable(good, 2, 8) == []
    assert "shape" in check_batchable(good, 3, 8)[0]
    coplanar = good.copy()
    coplanar[0] = trimesh.creation.box((0.04, 0.04, 0.04)).vertices  # a cube: coplanar faces
    assert any("hull 0" in p for p in check_batchable(coplanar, 2, 8))
    inner = good.copy()
    inner[1, 0] = inner[1].mean(axis=0)  # one point inside: only 7 extreme vertices
    assert any("hull 1: 7 vertices" in p for p in check_batchable(inner, 2, 8))


def test_fidelity_of_an_exact_and_an_inflated_stand_in():
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    exact = to_fixed_vertices(box.vertices, 16)[None]
    report = fidelity(box, exact, samples=50_000)
    assert report["volume_iou"] > 0.97
    assert report["mesh_to_hulls_p95_m"] < 1e-3 and report["hulls_to_mesh_p95_m"] < 1e-3
    inflated = to_fixed_vertices(box.vertices * 1.5, 16)[None]
    report = fidelity(box, inflated, samples=50_000)
    assert report["volume_iou"] == pytest.approx(1 / 1.5**3, abs=0.03)
    assert report["mesh_to_hulls_mean_m"] > 0.005


def test_mug_like_shape_end_to_end(tmp_path):
    """CoACD (subprocess, cached) -> 4 x 16 hulls; the cavity is filled, so the IoU is honest, not ~1."""
    mug = _mug_like()
    assert mug.is_watertight
    config = CoacdConfig(
        resolution=500, mcts_iterations=20, mcts_nodes=10, mcts_max_depth=2, preprocess_resolution=30
    )
    raw = decompose(mug, config, cache=tmp_path, name="mug-like")
    assert (tmp_path / "coacd" / f"{cache_key(mug, config)}.npz").exists()
    again = decompose(mug, config, cache=tmp_path)  # from the cache: identical
    assert len(again) == len(raw) and all(np.array_equal(a, b) for a, b in zip(again, raw, strict=True))
    hulls = batchable_hulls(raw, 4, 16)
    assert check_batchable(hulls, 4, 16) == []
    report = fidelity(mug, hulls, samples=50_000)
    assert 0.2 < report["volume_iou"] < 0.9  # the hull union fills much of the cup's cavity
    assert report["mesh_to_hulls_mean_m"] < 0.01


def test_coacd_timeout_is_a_clear_error(tmp_path):
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    with pytest.raises(DatasetError) as info:
        decompose(box, CoacdConfig(timeout_s=0.05), cache=tmp_path, name="slow_box")
    assert "slow_box: CoACD did not finish within 0.05 s" in str(info.value)
    assert not (tmp_path / "coacd").exists()  # nothing cached from a failed run


def test_mujoco_sees_v_vertices_and_2v_minus_4_faces_for_every_hull():
    """The contract with the MJX env: MuJoCo's own hull of each of our hulls has the same size."""
    import mujoco

    rng = np.random.default_rng(3)
    raw = [_cube([0, 0, 0]), _cube([0.1, 0, 0])] + [rng.normal(size=(80, 3)) * 0.02 + [0, 0.1, 0]]
    hulls = batchable_hulls(raw, 4, 16)
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="object")
    for k, h in enumerate(hulls):
        spec.add_mesh(name=f"hull{k}", uservert=h.astype(np.float64).ravel().tolist())
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"hull{k}")
    model = spec.compile()
    assert model.mesh_vertnum.tolist() == [16] * 4
    assert model.mesh_facenum.tolist() == [28] * 4
