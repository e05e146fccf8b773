"""The dataset hash names what a policy was trained on: it must follow the content training and
eval read (hulls, SDF, grasps, category, split) and nothing else, so that a re-bake after an
unrelated code change, or the dataset without its visual meshes, is the same dataset."""

import copy
import json

import pytest

from fcg.dataset_tools.paths import dataset_hash
from fcg.errors import DatasetError

ENTRY = {
    "category": "drill",
    "split": "train",
    "source": "generated",
    "path": "drill/drill_000",
    "artifacts": {
        f: f"{f}-digest" for f in ("visual.obj", "collision.npz", "sdf.npz", "meta.json", "grasps.json")
    },
    "grip_ok": True,
    "grip_mjx": "3/3",
}
MANIFEST = {"format": 1, "name": "builtin", "settings": {"sdf": {"resolution": 64}}, "categories": ["drill"],
            "splits": {"train": ["drill_000"], "test": []}, "instances": {"drill_000": ENTRY}}  # fmt: skip


def _hash(tmp_path, manifest) -> str:
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    return dataset_hash(tmp_path)


def _edited(path: tuple, value):
    m = copy.deepcopy(MANIFEST)
    node = m["instances"]["drill_000"]
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return m


@pytest.mark.parametrize(
    "path, value",
    [
        (("artifacts", "meta.json"), "other"),
        (("artifacts", "visual.obj"), None),
        (("grip_mjx",), "1/3"),
        (("source",), "imported"),
        (("path",), "elsewhere"),
    ],  # fmt: skip
)
def test_provenance_does_not_change_the_hash(tmp_path, path, value):
    assert _hash(tmp_path, _edited(path, value)) == _hash(tmp_path, MANIFEST) != ""


@pytest.mark.parametrize(
    "path, value",
    [
        (("artifacts", "grasps.json"), "other"),
        (("artifacts", "sdf.npz"), "other"),
        (("artifacts", "collision.npz"), "other"),
        (("split",), "test"),
        (("category",), "mug"),
    ],  # fmt: skip
)
def test_content_changes_the_hash(tmp_path, path, value):
    assert _hash(tmp_path, _edited(path, value)) != _hash(tmp_path, MANIFEST)


def test_no_manifest_is_no_hash_and_a_broken_one_names_the_file(tmp_path):
    assert dataset_hash(tmp_path) == ""
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="manifest.json"):
        dataset_hash(tmp_path)
