"""Property-based tests: mesh import and grasp parsing take any input and either succeed or raise
DatasetError naming the source, never another exception."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fcg.dataset_tools.grasps import Grasps, parse_grasps
from fcg.dataset_tools.mesh_io import import_mesh
from fcg.errors import DatasetError

coordinate = st.one_of(
    st.floats(-0.2, 0.2),
    st.sampled_from([0.0, 1e-12, -1e-12, 1e6, -1e9, math.nan, math.inf, -math.inf]),
)


@st.composite
def meshes(draw):
    """Vertex and face arrays as a file could hold them: duplicates, degenerate and flat faces,
    out-of-range indices, NaN/inf and huge coordinates."""
    n = draw(st.integers(0, 24))
    vertices = draw(hnp.arrays(np.float64, (n, 3), elements=coordinate))
    if draw(st.booleans()) and n:  # often a plain scaled box-like cloud
        vertices = np.nan_to_num(vertices, nan=0.0, posinf=0.1, neginf=-0.1)
    m = draw(st.integers(0, 40))
    top = max(n, 1) + draw(st.sampled_from([0, 0, 0, 3]))  # sometimes indices past the end
    faces = draw(hnp.arrays(np.int64, (m, 3), elements=st.integers(0, top - 1)))
    return vertices, faces


def _write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    path.write_text("\n".join(lines) + "\n")


@st.composite
def damaged_boxes(draw):
    """A closed box (random size, jittered corners, units of m, mm or um) with random damage:
    dropped, duplicated or degenerate faces and poisoned vertices."""
    import trimesh

    size = draw(st.tuples(*[st.floats(0.005, 0.5)] * 3))
    box = trimesh.creation.box(size)
    vertices = np.asarray(box.vertices) + draw(
        hnp.arrays(np.float64, (8, 3), elements=st.floats(-0.002, 0.002))
    )
    vertices = vertices * draw(st.sampled_from([1.0, 1.0, 1000.0, 1e-6]))
    faces = np.asarray(box.faces)
    drop = draw(st.lists(st.integers(0, 11), max_size=3, unique=True))
    faces = np.delete(faces, drop, axis=0)
    extra = draw(hnp.arrays(np.int64, (draw(st.integers(0, 4)), 3), elements=st.integers(0, 7)))
    faces = np.concatenate([faces, extra])
    if draw(st.integers(0, 5)) == 0:
        vertices[draw(st.integers(0, 7)), draw(st.integers(0, 2))] = draw(
            st.sampled_from([math.nan, math.inf])
        )
    return vertices, faces


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(meshes(), damaged_boxes()), st.sampled_from(["obj", "stl", "ply"]))
def test_mesh_import_succeeds_or_raises_dataset_error(mesh, suffix):
    vertices, faces = mesh
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"random.{suffix}"
        if suffix == "obj":
            _write_obj(path, vertices, faces)
        else:  # binary STL / PLY as trimesh writes them (its own exporters take any arrays)
            import trimesh

            valid = faces[(faces < len(vertices)).all(axis=1)] if len(vertices) else faces[:0]
            trimesh.Trimesh(vertices, valid, process=False).export(path)
        try:
            result = import_mesh(path)
        except DatasetError as exc:
            assert str(path) in str(exc)
            event("refused")
            return
        event("imported")
        mesh_out = result.mesh
        assert np.isfinite(mesh_out.vertices).all() and len(mesh_out.faces) >= 4
        assert 0.03 - 1e-9 <= mesh_out.extents.max() <= 1.0 + 1e-9  # landed in a plausible size


json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=3),
)
vectors = st.lists(st.one_of(st.floats(-0.3, 0.3), json_leaf), min_size=0, max_size=6)
grasp_part = st.dictionaries(
    st.sampled_from(["hand_pos", "hand_quat", "joints", "index_tip", "extra"]),
    st.one_of(vectors, json_leaf),
    max_size=4,
)


def _unit_floats(n):
    return st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)


well_formed = st.fixed_dictionaries(
    {},
    optional={
        "explicit": st.fixed_dictionaries(
            {"hand_pos": st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3), "hand_quat": _unit_floats(4),
             "joints": st.lists(st.floats(-0.5, 2.0), min_size=5, max_size=5)}
        ),
        "constraint": st.fixed_dictionaries(
            {"index_tip": st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3), "hand_quat": _unit_floats(4)}
        ),
    },
)  # fmt: skip
grasp_doc = st.one_of(
    well_formed,
    st.dictionaries(
        st.sampled_from(["explicit", "constraint", "power"]), st.one_of(grasp_part, json_leaf), max_size=3
    ),
    json_leaf,
    st.lists(json_leaf, max_size=3),
)


@settings(max_examples=400, deadline=None)
@given(grasp_doc, st.booleans())
def test_grasp_parsing_accepts_or_raises_dataset_error(doc, with_bounds):
    bounds = ([-0.06, -0.03, -0.02], [0.06, 0.03, 0.02]) if with_bounds else None
    try:
        grasps = parse_grasps(doc, "g.json", bounds=bounds)
    except DatasetError as exc:
        assert "g.json" in str(exc)
        event("refused")
        return
    event("accepted")
    assert isinstance(grasps, Grasps)
    data = grasps.to_dict()
    assert json.loads(json.dumps(data, allow_nan=False)) == data  # what was accepted is finite JSON
    for part in data.values():
        q = np.asarray(part["hand_quat"])
        assert abs(np.linalg.norm(q) - 1.0) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=64))
def test_grasp_file_of_any_bytes(tmp_path_factory, data):
    from fcg.dataset_tools.grasps import load_grasps

    path = tmp_path_factory.getbasetemp() / "bytes-grasps.json"
    path.write_bytes(data)
    try:
        load_grasps(path)
    except DatasetError as exc:
        assert str(path) in str(exc)
