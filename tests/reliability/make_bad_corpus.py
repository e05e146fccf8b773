"""Write the committed bad-input corpus under tests/data/bad/ (meshes, grasps, mcap, runs).

Deterministic: running it again rewrites identical files. The 2M-face mesh is not committed;
tests build it in tmp_path with :func:`big_mesh`. Run: ``.venv/bin/python tests/reliability/make_bad_corpus.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"


def _obj(vertices, faces) -> str:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, int).tolist()]
    return "\n".join(lines) + "\n"


def big_mesh(faces: int = 2_000_000) -> trimesh.Trimesh:
    """A closed cylinder (0.2 m x 0.05 m radius) with ``faces`` triangles (4 per section)."""
    return trimesh.creation.cylinder(radius=0.05, height=0.2, sections=faces // 4)


def meshes(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    box = trimesh.creation.box((0.12, 0.06, 0.04))
    (out / "empty.obj").write_bytes(b"")
    (out / "garbage.stl").write_bytes(
        np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    )
    (out / "garbage.ply").write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 99999\n" + bytes(range(256))
    )
    (out / "one_triangle.obj").write_text(_obj([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]]))
    (out / "only_vertices.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n")
    nan = np.asarray(box.vertices, float).copy()
    nan[3] = np.nan
    (out / "nan_coordinates.obj").write_text(_obj(nan, box.faces).replace("nan", "nan"))
    (out / "huge_coordinates.obj").write_text(_obj(np.asarray(box.vertices) * 1e12, box.faces))
    (out / "millimetre_box.obj").write_text(_obj(np.asarray(box.vertices) * 1000.0, box.faces))
    flat = np.asarray(box.vertices).copy()
    flat[:, 2] = 0.0
    (out / "flat_zero_volume.obj").write_text(_obj(flat, box.faces))
    # two boxes pushed into each other and written as one surface: faces cross faces
    other = trimesh.creation.box((0.06, 0.12, 0.04))
    other.apply_translation((0.02, 0.0, 0.01))
    crossed = trimesh.util.concatenate([box, other])
    (out / "self_intersecting.obj").write_text(_obj(crossed.vertices, crossed.faces))
    sheet = trimesh.creation.box((0.12, 0.06, 0.04))
    keep = sheet.face_normals[:, 2] < 0.5  # drop the lid: an open box
    (out / "open_box.obj").write_text(_obj(sheet.vertices, sheet.faces[keep]))
    (out / "bad_index.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 99\nf 2 3 4\nf 1 3 4\n"
    )
    (out / "tiny_cube.obj").write_text(_obj(np.asarray(box.vertices) * 1e-6, box.faces))
    (out / "wrong_suffix.txt").write_text(_obj(box.vertices, box.faces))


# Palm facing down (180 deg about x): the hand and its approach from above stay off the table
# (validate rejects targets in the table with the object upright).
GOOD_EXPLICIT = {
    "hand_pos": [0.0, 0.0, 0.08],
    "hand_quat": [0.0, 1.0, 0.0, 0.0],
    "joints": [0.1, 0.2, 0.3, 0.3, 0.3],
}
GOOD_CONSTRAINT = {"index_tip": [0.02, 0.0, 0.0], "hand_quat": [0.0, 1.0, 0.0, 0.0]}


def grasps(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cases = {
        "missing_field.json": {"explicit": {"hand_pos": [0, 0, 0.1], "hand_quat": [1, 0, 0, 0]}},
        "zero_norm_quaternion.json": {"constraint": {**GOOD_CONSTRAINT, "hand_quat": [0, 0, 0, 0]}},
        "target_far_outside.json": {"constraint": {**GOOD_CONSTRAINT, "index_tip": [3.0, 0.0, 0.0]}},
        "wrong_length.json": {"explicit": {**GOOD_EXPLICIT, "joints": [0.1, 0.2, 0.3]}},
        "not_numbers.json": {"explicit": {**GOOD_EXPLICIT, "hand_pos": ["a", 0, 0]}},
        "nan_value.json": {"constraint": {**GOOD_CONSTRAINT, "index_tip": [float("nan"), 0, 0]}},
        "unknown_key.json": {"explicit": GOOD_EXPLICIT, "power": {}},
        "empty_object.json": {},
        "list_not_object.json": [1, 2, 3],
    }
    for name, data in cases.items():
        (out / name).write_text(json.dumps(data) + "\n")
    (out / "not_json.json").write_text("{explicit: [1, 2\n")
    (out / "not_utf8.json").write_bytes(b"\xff\xfe\x00{")


def mcap(out: Path) -> None:
    """Bytes that are not a readable recording (a recording needs the recorder: built in the test)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "wrong_magic.mcap").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    (out / "empty.mcap").write_bytes(b"")
    (out / "only_magic.mcap").write_bytes(b"\x89MCAP0\r\n")


def runs(out: Path) -> None:
    """Run folders with one thing broken each (meta.json is otherwise minimal but complete)."""

    def meta(run_id: str) -> dict:
        return {
            "id": run_id,
            "name": "bad",
            "tags": [],
            "group": None,
            "preset": "toy",
            "seed": 0,
            "status": "interrupted",
            "start_time": "2026-12-13T09:00:00.000+00:00",
            "end_time": None,
        }

    ids = {
        "missing_config": "20261213-090000-000001-0001",
        "corrupt_meta": "20261213-090000-000002-0002",
        "corrupt_checkpoint": "20261213-090000-000003-0003",
        "bad_config": "20261213-090000-000004-0004",
    }
    from fcg.config import load_config, to_yaml

    config_text = to_yaml(load_config("toy", []))
    for case, run_id in ids.items():
        folder = out / case / run_id
        (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
        (folder / "meta.json").write_text(json.dumps(meta(run_id), indent=2) + "\n")
        if case != "missing_config":
            (folder / "config.yaml").write_text(config_text)
    (out / "corrupt_meta" / ids["corrupt_meta"] / "meta.json").write_text('{"id": "2026121')
    ckpt = out / "corrupt_checkpoint" / ids["corrupt_checkpoint"] / "checkpoints" / "ckpt-000000001024.npz"
    ckpt.write_bytes(b"PK\x03\x04" + bytes(200))  # a zip header and nothing else
    (out / "bad_config" / ids["bad_config"] / "config.yaml").write_text("ppo:\n  num_envs: -3\n")


if __name__ == "__main__":
    meshes(BAD / "meshes")
    grasps(BAD / "grasps")
    mcap(BAD / "mcap")
    runs(BAD / "runs")
    print(sum(1 for p in BAD.rglob("*") if p.is_file()), "files under", BAD)
