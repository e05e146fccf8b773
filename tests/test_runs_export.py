"""``fcg runs export``: the exported policy acts exactly like its source, is small, names its dataset."""

import json

import jax
import numpy as np
import pytest

from fcg.cli import main
from fcg.config import load_config
from fcg.dataset_tools.manifest import FORMAT
from fcg.dataset_tools.paths import dataset_hash
from fcg.errors import RunError
from fcg.evaluate.evaluate import check_dataset, deterministic_policy, eval_env, load_policy_state
from fcg.runs.export import export_policy
from fcg.runs.registry import Registry
from fcg.train import ppo
from fcg.train.checkpoint import list_checkpoints, save_checkpoint
from fcg.train.trainer import train


def _fcg(*args):
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    assert exc.value.code == 0, args


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    config = load_config("toy", [f"logging.runs_root={root}", "logging.tensorboard=false"])
    run = Registry(root).create(config, name="source")
    train(run, config, stop_after_updates=4, show_progress=False)
    return root, run, config


def test_export_keeps_the_policy_drops_the_optimiser(trained, tmp_path):
    root, run, config = trained
    run.rollouts.mkdir(parents=True, exist_ok=True)
    (run.rollouts / "eval_train_000.mcap").write_bytes(b"an eval recording")  # travels with eval/
    (run.rollouts / "scratch.mcap").write_bytes(b"not the eval's")
    exported = export_policy(run, Registry(tmp_path), "best-toy")
    assert sorted(p.name for p in exported.rollouts.iterdir()) == ["eval_train_000.mcap"]
    (source,) = list_checkpoints(run.checkpoints)
    (copy,) = list_checkpoints(exported.checkpoints)
    env = eval_env(config, "train")
    a, meta_a = load_policy_state(config, env, source)
    b, meta_b = load_policy_state(exported.config(), env, copy)
    for x, y in zip(
        jax.tree.leaves((a.params, a.obs_stats)), jax.tree.leaves((b.params, b.obs_stats)), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    moments = [x for x in jax.tree.leaves(b.opt_state) if np.issubdtype(np.asarray(x).dtype, np.floating)]
    assert moments and all(not np.asarray(x).any() for x in jax.tree.leaves(b.opt_state))  # and the count
    assert any(np.asarray(x).any() for x in jax.tree.leaves(a.opt_state))  # the source had real moments
    obs = jax.random.normal(jax.random.PRNGKey(0), (8, env.obs_size))
    key = jax.random.PRNGKey(1)
    np.testing.assert_array_equal(
        deterministic_policy(config, a)(obs, key), deterministic_policy(config, b)(obs, key)
    )
    assert copy.stat().st_size < 0.6 * source.stat().st_size
    meta = exported.meta()
    assert (
        meta["name"] == "best-toy" and meta["status"] == "finished" and meta["exported_from"]["run"] == run.id
    )
    assert meta["env_steps"] == meta_a["env_steps"] == meta_b["env_steps"]
    assert (exported.path / "metrics.jsonl").read_text() == (run.path / "metrics.jsonl").read_text()


def test_exported_run_evaluates_and_refuses_resume(trained, tmp_path, capsys):
    root, run, _ = trained
    _fcg("runs", "export", run.id, "--name", "best-toy", "--root", str(root), "--to", str(tmp_path))
    _fcg("eval", "best-toy", "--root", str(tmp_path), "--attempts", "2")
    (exported,) = Registry(tmp_path).list()
    assert json.loads((exported.eval_dir / "results.json").read_text())["splits"]
    with pytest.raises(SystemExit) as exc:
        main(["train", "--resume", "best-toy", "--root", str(tmp_path)])
    assert exc.value.code == 2
    assert "exported policy" in capsys.readouterr().err.replace("\n", " ")


def test_export_without_checkpoint_or_dataset_is_a_clear_error(tmp_path):
    config = load_config("smoke", [f"dataset.root={tmp_path / 'nowhere'}"])
    run = Registry(tmp_path).create(config, name="empty")
    with pytest.raises(RunError, match="no checkpoint"):
        export_policy(run, Registry(tmp_path), "x")
    (run.checkpoints / "ckpt-000000000064.npz").write_bytes(b"")
    with pytest.raises(RunError, match="manifest.json: missing"):
        export_policy(run, Registry(tmp_path), "x")


def _run_trained_on(tmp_path, recorded_hash: str):
    """A smoke-config run over a one-file dataset under tmp whose meta says it trained on
    ``recorded_hash``: (dataset folder, config, run)."""
    dataset = tmp_path / "data"
    dataset.mkdir()
    (dataset / "manifest.json").write_text(json.dumps({"format": FORMAT, "instances": {}}))
    config = load_config("smoke", [f"dataset.root={dataset}"])
    run = Registry(tmp_path / "runs").create(config, name="p", extra_meta={"dataset_hash": recorded_hash})
    return dataset, config, run


def test_eval_refuses_a_dataset_other_than_the_trained_one(tmp_path):
    dataset, config, run = _run_trained_on(tmp_path, "0123456789abcdef")
    with pytest.raises(RunError, match="trained on dataset 0123456789abcdef"):
        check_dataset(run, config)
    run.update_meta(dataset_hash=dataset_hash(dataset))
    check_dataset(run, config)  # the same manifest: accepted


def test_export_names_the_dataset_the_run_recorded_not_todays(tmp_path):
    """A run records its dataset's hash when it trains; exporting it after a re-bake keeps that hash
    (the dataset on disk now is not the one the policy learned on), unless --dataset names one."""
    dataset, config, run = _run_trained_on(tmp_path, "0123456789abcdef")
    state = ppo.init_train_state(jax.random.PRNGKey(0), 5, 6, 11, config.ppo)
    save_checkpoint(run.checkpoints, jax.device_get(state), {"env_steps": 64, "run_id": run.id}, 1)
    out = Registry(tmp_path / "out")
    assert export_policy(run, out, "recorded").meta()["dataset_hash"] == "0123456789abcdef"
    named = export_policy(run, out, "named", dataset=dataset).meta()["dataset_hash"]
    assert named == dataset_hash(dataset) != "0123456789abcdef"


def test_export_names_the_baked_dataset_and_eval_says_which_preset_bakes_it(tmp_path):
    """The smoke PPO trained on the default dataset (``dataset.root``): the export's config names
    that dataset (its manifest's name), and eval, not finding it, names the preset that bakes it."""
    dataset, config, run = _run_trained_on(tmp_path, "0123456789abcdef")
    (dataset / "manifest.json").write_text(json.dumps({"format": FORMAT, "name": "builtin", "instances": {}}))
    state = ppo.init_train_state(jax.random.PRNGKey(0), 5, 6, 11, config.ppo)
    save_checkpoint(run.checkpoints, jax.device_get(state), {"env_steps": 64, "run_id": run.id}, 1)
    exported = export_policy(run, Registry(tmp_path / "out"), "p")
    exported_config = exported.config()
    assert exported_config.dataset.name == "builtin" and exported_config.dataset.root is None
    assert exported_config.preset == "smoke"
    with pytest.raises(RunError, match="bake it with `fcg dataset bake --preset paper-constraint`"):
        check_dataset(exported, exported_config)
