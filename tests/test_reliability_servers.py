"""The servers bind the loopback address by default, and no name reaches outside its folder.

``fcg view`` and ``fcg dataset annotate`` are started as subprocesses with their defaults (only ``--port 0``);
the listening socket is read from /proc/net/tcp. Run names, instance names and rollout files are
tried with ``../``, absolute paths and symlinks; the annotation app's save is checked to change
nothing outside its dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import time
from pathlib import Path

import pytest
from _viewer_models import scene_model
from test_record import _simulate, _write
from test_reliability_inputs import FCG, assert_refused, snapshot
from test_viewer_annotate import make_dataset

from fcg.errors import DatasetError, RunError
from fcg.runs.registry import Registry, Run, validate_name

TRAVERSAL_NAMES = ["../evil", "/etc/passwd", "a/b", "..", ".", ".hidden", "x\n", "", "a" * 65, "~root"]


def _listening(port: int) -> list[str]:
    """Local addresses (dotted IPv4, or 'ipv6:<hex>') listening on ``port``."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if int(hex_port, 16) != port or state != "0A":  # 0A: LISTEN
                continue
            if len(address) == 8:
                found.append(".".join(str(int(address[i : i + 2], 16)) for i in (6, 4, 2, 0)))
            else:
                found.append("ipv6:" + address)
    return found


def _serve_and_check(args: list[str], tmp_path: Path, name: str) -> None:
    log = tmp_path / f"{name}.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([FCG, *args, "--port", "0"], stdout=out, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 120
        port = None
        while time.monotonic() < end and proc.poll() is None and port is None:
            match = re.search(r"http://([^:/\s]+):(\d+)", log.read_text())
            port = int(match.group(2)) if match else None
            time.sleep(0.1)
        assert port, log.read_text()
        assert match.group(1) == "127.0.0.1"
        assert _listening(port) == ["127.0.0.1"], _listening(port)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_viewer_binds_loopback_by_default(tmp_path):
    model = scene_model()
    path = _write(tmp_path / "ep.mcap", model, [_simulate(model, 3, seed=0)])
    _serve_and_check(["view", str(path)], tmp_path, "view")


def test_annotation_app_binds_loopback_by_default(tmp_path):
    _serve_and_check(["dataset", "annotate", str(make_dataset(tmp_path / "ds"))], tmp_path, "annotate")


@pytest.mark.parametrize("name", TRAVERSAL_NAMES, ids=repr)
def test_run_names_cannot_escape(name, tmp_path):
    with pytest.raises(RunError, match="invalid run name"):
        validate_name(name)


def test_traversal_names_on_the_cli_create_nothing(tmp_path):
    root = tmp_path / "runs"
    for option in ("--name", "--group", "--tags"):
        res = subprocess.run(
            [FCG, "train", "--preset", "toy", option, "../escaped", "--root", str(root)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert_refused(res, "../escaped", "invalid")
    assert not root.exists() or Registry(root).ids() == []
    assert not (tmp_path / "escaped").exists()


def test_run_lookup_and_removal_stay_in_the_root(tmp_path):
    registry = Registry(tmp_path / "runs")
    (tmp_path / "runs").mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "meta.json").write_text("{}")
    for bad in ("../outside/x", "..", ".", "/nonexistent/run", "runs/../outside"):
        with pytest.raises(RunError):
            registry.get(bad)
    with pytest.raises(RunError, match="refusing to delete"):
        registry.remove(Run(outside))
    assert (outside / "meta.json").exists()


def test_viewer_skips_rollouts_symlinked_from_outside(tmp_path):
    from fcg.config import load_config
    from fcg.viewer.replay import resolve_sources

    model = scene_model()
    secret = _write(tmp_path / "elsewhere.mcap", model, [_simulate(model, 2, seed=0)])
    run = Registry(tmp_path / "runs").create(load_config("toy", []), command=["fcg"])
    (run.rollouts / "linked.mcap").symlink_to(secret)
    with pytest.raises(Exception, match="no .mcap rollouts"):
        resolve_sources(run.id, tmp_path / "runs")
    _write(run.rollouts / "own.mcap", model, [_simulate(model, 2, seed=1)])
    assert [p.name for p in resolve_sources(run.id, tmp_path / "runs")] == ["own.mcap"]


@pytest.mark.parametrize(
    "bad", ["../elsewhere/cat/evil", "/etc/passwd", "mug/../../elsewhere", "cat/evil", ""]
)
def test_annotation_instance_names_cannot_escape(bad, tmp_path):
    from fcg.viewer.annotate import list_instances, resolve_instance

    root = make_dataset(tmp_path / "ds")
    outside = make_dataset(tmp_path / "elsewhere", instances=("cat/evil",))
    (root / "cat").mkdir()
    (root / "cat" / "evil").symlink_to(outside / "cat" / "evil")
    with pytest.raises(DatasetError):
        resolve_instance(list_instances(root), bad)


def test_annotation_app_never_writes_outside_the_dataset(tmp_path):
    """Save through the app, with grasps.json a symlink to a file outside: the link is replaced by a
    file in the dataset, the outside file and everything else outside the dataset stay unchanged."""
    from fcg.viewer.annotate import AnnotateApp

    root = make_dataset(tmp_path / "ds", instances=("mug/mug_000",))
    victim = tmp_path / "victim.json"
    victim_text = json.dumps(
        {"constraint": {"index_tip": [0.0, 0.0, 0.05], "hand_quat": [1.0, 0.0, 0.0, 0.0]}}
    )
    victim.write_text(victim_text)  # a valid grasp, so the app loads it through the link
    (root / "mug" / "mug_000" / "grasps.json").symlink_to(victim)
    outside_before = {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("ds")}
    app = AnnotateApp(root, port=0)
    try:
        app.hand_gizmo.position = (0.0, 0.0, 0.12)
        app.target_gizmo.position = (0.03, 0.0, 0.05)
        app.on_target_gizmo("end")
        saved = app.save()
    finally:
        app.stop()
    assert saved is not None
    grasps = root / "mug" / "mug_000" / "grasps.json"
    assert not grasps.is_symlink() and json.loads(grasps.read_text()) == saved
    assert victim.read_text() == victim_text
    after = {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("ds")}
    assert after == outside_before
    assert hashlib.sha256(victim.read_bytes()).hexdigest() == outside_before["victim.json"]
