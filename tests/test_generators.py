"""Procedural generators: determinism, watertightness, paper size ranges, functional parts, spread."""

from __future__ import annotations

import hashlib

import igl
import numpy as np
import pytest

from fcg.dataset_tools.generators import CATEGORIES, GeneratedObject, generate
from fcg.errors import DatasetError

N_DEFAULT = 13  # the default dataset: 13 instances per category

# Paper ranges (issue 3), (x, y, z) = length, width, height in metres.
SIZE_RANGES = {
    "drill": ((0.23, 0.27), (0.07, 0.09), (0.23, 0.30)),
    "spray_bottle": ((0.09, 0.13), (0.05, 0.08), (0.22, 0.29)),
    "mug": ((0.14, 0.18), (0.09, 0.12), (0.12, 0.15)),
}


def mesh_hash(obj: GeneratedObject) -> str:
    return hashlib.sha256(obj.mesh.vertices.tobytes() + obj.mesh.faces.tobytes()).hexdigest()


def sdf(obj: GeneratedObject, points) -> np.ndarray:
    """Signed distance to the mesh, negative inside (exact sign: the meshes are closed)."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    f = obj.mesh.faces.astype(np.int64)
    return igl.signed_distance(pts, obj.mesh.vertices, f, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)[0]


def hits_material(obj: GeneratedObject, start, direction, length: float = 0.2, step: float = 0.0005) -> bool:
    """Whether the segment from ``start`` along ``direction`` passes through the solid."""
    ts = np.arange(step, length, step)
    return bool((sdf(obj, np.asarray(start) + ts[:, None] * np.asarray(direction)) < 0).any())


@pytest.fixture(scope="module")
def dataset() -> dict[str, list[GeneratedObject]]:
    return {c: [generate(c, i) for i in range(N_DEFAULT)] for c in CATEGORIES}


def test_same_triple_gives_identical_mesh_and_order_does_not_matter():
    for category in CATEGORIES:
        first = generate(category, 4, seed=3)
        generate(category, 9, seed=3)  # generating others in between changes nothing
        again = generate(category, 4, seed=3)
        assert mesh_hash(first) == mesh_hash(again)
        assert first.params == again.params and first.parts == again.parts
        assert mesh_hash(generate(category, 5, seed=3)) != mesh_hash(first)
        assert mesh_hash(generate(category, 4, seed=4)) != mesh_hash(first)


def test_instance_ids_and_bad_arguments():
    assert generate("mug", 7).instance_id == "mug_007"
    with pytest.raises(DatasetError, match="unknown category 'hammer'"):
        generate("hammer", 0)
    with pytest.raises(DatasetError, match="index and seed must be >= 0"):
        generate("drill", -1)


def test_meshes_are_closed_manifolds_with_moderate_face_counts(dataset):
    for objects in dataset.values():
        for obj in objects:
            mesh = obj.mesh
            assert mesh.is_watertight and mesh.is_winding_consistent, obj.instance_id
            assert mesh.volume > 1e-4, obj.instance_id  # > 100 cm^3, outward normals
            assert 1500 <= len(mesh.faces) <= 10000, (obj.instance_id, len(mesh.faces))
            assert len(mesh.split(only_watertight=False)) == 1, f"{obj.instance_id} has loose pieces"


def test_object_frame_is_bbox_centred_and_sizes_in_paper_ranges(dataset):
    for category, objects in dataset.items():
        for obj in objects:
            lo, hi = obj.mesh.bounds
            np.testing.assert_allclose(lo + hi, 0.0, atol=1e-9)
            for axis, (a, b) in enumerate(SIZE_RANGES[category]):
                assert a <= hi[axis] - lo[axis] <= b, (obj.instance_id, "xyz"[axis], hi[axis] - lo[axis])


def test_part_directions_are_unit_vectors(dataset):
    for objects in dataset.values():
        for obj in objects:
            for name, value in obj.parts.items():
                if name.endswith(("_dir", "_axis")):
                    assert np.linalg.norm(value) == pytest.approx(1.0), (obj.instance_id, name)


@pytest.mark.parametrize("category", ["drill", "spray_bottle"])
def test_trigger_point_on_the_trigger_surface_and_press_dir_into_it(dataset, category):
    for obj in dataset[category]:
        tp, press = np.asarray(obj.parts["trigger_point"]), np.asarray(obj.parts["trigger_press_dir"])
        assert abs(sdf(obj, tp)[0]) < 0.003, obj.instance_id
        assert sdf(obj, tp + 0.002 * press)[0] < 0, (
            f"{obj.instance_id}: pressing does not go into the trigger"
        )
        assert sdf(obj, tp - 0.004 * press)[0] > 0, f"{obj.instance_id}: the finger side is not free"
        assert press[0] < -0.8, f"{obj.instance_id}: the trigger is pressed backwards (-x)"
        assert sdf(obj, obj.parts["grip_center"])[0] < 0.003, f"{obj.instance_id}: grip centre off the grip"
        # The trigger is in front of the grip and above the grip centre (under the head/body).
        assert tp[0] > obj.parts["grip_center"][0] and tp[2] > obj.parts["grip_center"][2], obj.instance_id


def test_drill_layout(dataset):
    for obj in dataset["drill"]:
        lo, hi = obj.mesh.bounds
        tp, grip_axis = np.asarray(obj.parts["trigger_point"]), np.asarray(obj.parts["grip_axis"])
        assert obj.parts["tool_axis"] == [1.0, 0.0, 0.0]
        # Slanted grip: leans forward going up, by 5-25 degrees.
        assert 5 <= np.degrees(np.arccos(grip_axis[2])) <= 25 and grip_axis[0] > 0, obj.instance_id
        # Trigger just under the body: material (the body) right above it, in the upper half.
        assert hits_material(obj, tp + [0.0, 0.0, 0.001], [0.0, 0.0, 1.0], length=0.03), obj.instance_id
        assert tp[2] > 0.0, obj.instance_id
        # The chuck is the front end: the solid at +x is thin (radius < 2.5 cm) and at body height.
        front = obj.mesh.vertices[obj.mesh.vertices[:, 0] > hi[0] - 0.01]
        assert np.ptp(front[:, 1]) < 0.05 and front[:, 2].min() > 0.0, obj.instance_id
        # The battery is the bottom and the widest part.
        bottom = obj.mesh.vertices[obj.mesh.vertices[:, 2] < lo[2] + 0.01]
        assert np.ptp(bottom[:, 1]) == pytest.approx(hi[1] - lo[1], abs=0.004), obj.instance_id


def _chord(obj: GeneratedObject, centre, direction, half: float = 0.06, step: float = 0.0005) -> float:
    """Length of the solid along the line through ``centre`` (inside) in ``direction``."""
    ts = np.arange(-half, half, step)
    inside = sdf(obj, np.asarray(centre) + ts[:, None] * np.asarray(direction)) < 0
    return float(inside.sum() * step)


def test_drill_grip_is_a_section_the_hand_can_wrap(dataset):
    """docs/dataset-generators.md: 3.0-3.6 cm deep, 2.5-3.0 cm wide (taper 0.88-1.08 half-way:
    0.94-1.04), measured on the mesh across the grip centre; the index passes the grip's side and
    reaches round its front only for such a section."""
    for obj in dataset["drill"]:
        centre, front = obj.parts["grip_center"], -np.asarray(obj.parts["trigger_press_dir"])
        depth, width = _chord(obj, centre, front), _chord(obj, centre, [0.0, 1.0, 0.0])
        assert 0.030 * 0.94 - 0.002 <= depth <= 0.036 * 1.04 + 0.002, (obj.instance_id, depth)
        assert 0.025 * 0.94 - 0.002 <= width <= 0.030 * 1.04 + 0.002, (obj.instance_id, width)
        # the trigger protrudes 6-10 mm beyond the grip's front face (perpendicular to the grip axis)
        tp = np.asarray(obj.parts["trigger_point"])
        axis = np.asarray(obj.parts["grip_axis"])
        offset = tp - np.asarray(centre)
        ahead = offset - (offset @ axis) * axis
        assert np.linalg.norm(ahead) - depth / 2 <= 0.010 + 0.004, (obj.instance_id, np.linalg.norm(ahead))


def test_spray_bottle_nozzle_points_forward(dataset):
    for obj in dataset["spray_bottle"]:
        hi = obj.mesh.bounds[1]
        front = obj.mesh.vertices[obj.mesh.vertices[:, 0] > hi[0] - 0.003]
        assert front[:, 2].min() > hi[2] - 0.06, f"{obj.instance_id}: the front-most part is not the head"
        assert obj.parts["grip_axis"] == [0.0, 0.0, 1.0]


def test_spray_bottle_grip_is_a_section_the_hand_can_wrap(dataset):
    """docs/dataset-generators.md: below the cap a 2.8-3.1 cm deep, 2.5-2.9 cm wide grip reaching
    7 cm below the trigger point (the hand's span below its index), the trigger's front 8-14 mm
    ahead of the grip's front, and nothing above the grip's bottom behind the grip's back (the
    palm's place), measured on the mesh."""
    for obj in dataset["spray_bottle"]:
        centre, tp = np.asarray(obj.parts["grip_center"]), np.asarray(obj.parts["trigger_point"])
        depth, width = _chord(obj, centre, [1.0, 0.0, 0.0]), _chord(obj, centre, [0.0, 1.0, 0.0])
        assert 0.028 - 0.002 <= depth <= 0.031 + 0.002, (obj.instance_id, depth)
        assert 0.025 - 0.002 <= width <= 0.029 + 0.002, (obj.instance_id, width)
        low = centre + [0.0, 0.0, tp[2] - 0.07 - centre[2]]
        assert _chord(obj, low, [1.0, 0.0, 0.0]) <= 0.031 + 0.002, (obj.instance_id, "grip too short")
        front = centre[0] + depth / 2
        assert 0.008 - 0.002 <= tp[0] - front <= 0.014 + 0.002, (obj.instance_id, tp[0] - front)
        v = obj.mesh.vertices
        above = v[v[:, 2] > low[2]]
        assert above[:, 0].min() >= centre[0] - depth / 2 - 0.001, (obj.instance_id, above[:, 0].min())


def test_mug_handle_has_a_through_hole_at_minus_x(dataset):
    for obj in dataset["mug"]:
        c = np.asarray(obj.parts["handle_opening_center"])
        body_left = obj.mesh.bounds[1][0] - obj.params["width_y"]  # the body spans [hi - width, hi] in x
        assert c[0] < body_left, f"{obj.instance_id}: the handle is not at -x"
        assert sdf(obj, c)[0] > 0.008, f"{obj.instance_id}: the opening centre is not free"
        for direction in ([1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]):
            assert hits_material(obj, c, direction), (obj.instance_id, direction)
        axis = np.asarray(obj.parts["handle_axis"])
        assert abs(axis[1]) == pytest.approx(1.0)
        for sign in (1, -1):  # a through hole: nothing along the handle axis either way
            assert not hits_material(obj, c, sign * axis), obj.instance_id
        assert sdf(obj, obj.parts["grip_center"])[0] < 0.0, (
            f"{obj.instance_id}: grip centre not in the handle"
        )
        grip_axis = np.asarray(obj.parts["grip_axis"])  # along the handle's outer bar, upwards
        assert grip_axis[1] == 0.0 and np.degrees(np.arccos(grip_axis[2])) < 35, obj.instance_id
        on_bar = np.asarray(obj.parts["grip_center"]) + 0.01 * grip_axis
        assert sdf(obj, on_bar)[0] < 0.0, f"{obj.instance_id}: grip axis leaves the bar"


def test_mug_is_hollow_with_a_floor(dataset):
    for obj in dataset["mug"]:
        lo, hi = obj.mesh.bounds
        rim = obj.parts["rim_height"]
        assert rim == pytest.approx(hi[2], abs=1e-6)
        body_axis = np.array([hi[0] - obj.params["width_y"] / 2, 0.0])
        # Straight down the body axis from above the rim: free, then the floor.
        ts = np.linspace(rim - 0.005, lo[2] + 0.001, 200)
        inside = sdf(obj, np.column_stack([np.full_like(ts, body_axis[0]), np.zeros_like(ts), ts])) < 0
        assert not inside[:150].any(), f"{obj.instance_id}: the cavity is not open"
        assert inside[-1], f"{obj.instance_id}: no floor"
        cavity_volume = np.pi * (obj.params["width_y"] / 2) ** 2 * (hi[2] - lo[2])
        assert obj.mesh.volume < 0.5 * cavity_volume, f"{obj.instance_id}: looks solid"


def test_categories_have_real_spread(dataset):
    for category, objects in dataset.items():
        extents = np.array([o.mesh.extents for o in objects])
        for axis, (a, b) in enumerate(SIZE_RANGES[category]):
            assert np.ptp(extents[:, axis]) > 0.35 * (b - a), (category, "xyz"[axis])
        volumes = np.array([o.mesh.volume for o in objects])
        assert volumes.std() / volumes.mean() > 0.05, category
        assert len({mesh_hash(o) for o in objects}) == len(objects)
    spray = [o.params["section_exponent"] for o in dataset["spray_bottle"]]
    assert min(spray) < 2.5 and max(spray) > 3.0, "spray bottles need both round and boxy sections"
    handles = [o.params["handle_exponent"] for o in dataset["mug"]]
    assert np.ptp(handles) > 0.3, "mug handles should range from C to D shapes"
    slants = [o.params["grip_slant_deg"] for o in dataset["drill"]]
    assert np.ptp(slants) > 6.0


def test_preview_grid_writes_a_png(tmp_path, dataset):
    from fcg.dataset_tools.generator_preview import render_grid

    out = tmp_path / "grid.png"
    render_grid([objs[0] for objs in dataset.values()], out, columns=3)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_many_instances_stay_valid():
    """Beyond the default 13: 100 instances per category over two seeds stay closed and in range."""
    for category in CATEGORIES:
        for seed in (1, 2):
            for index in range(50):
                obj = generate(category, index, seed)
                assert obj.mesh.is_watertight and obj.mesh.volume > 0, obj.instance_id
                for axis, (a, b) in enumerate(SIZE_RANGES[category]):
                    assert a <= obj.mesh.extents[axis] <= b, (obj.instance_id, seed, "xyz"[axis])
