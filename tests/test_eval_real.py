"""``fcg eval`` on the real MJX env: a run's checkpoint evaluated with the protocol, results and
MCAP rollouts written. The policy is an untrained checkpoint (training is test_train's business;
what is tested here is the eval plumbing on the robot scene). One compile of the protocol's
scan: slow."""

import json

import jax
import numpy as np
import pytest

from fcg.evaluate.evaluate import eval_env, evaluate_run, resolve_target
from fcg.record import read_recording
from fcg.runs.registry import Registry
from fcg.train import ppo
from fcg.train.checkpoint import save_checkpoint


@pytest.mark.slow
@pytest.mark.timeout(2400)  # one compile of the scan: 5-15 min under load
def test_eval_of_a_real_env_run_writes_results_and_rollouts(smoke_dataset, tmp_path):
    config = smoke_dataset.model_copy(deep=True)
    config.eval.num_envs, config.eval.attempts, config.eval.record_rollouts = 3, 2, 2
    config.eval.episode_steps = 40
    run = Registry(tmp_path / "runs").create(config, name="evalreal", command=["test"])
    env = eval_env(config, "train")
    state = ppo.init_train_state(
        jax.random.PRNGKey(0), env.obs_size, env.privileged_obs_size, env.action_size, config.ppo
    )
    save_checkpoint(run.checkpoints, jax.device_get(state), {"env_steps": 0, "run_id": run.id}, 1)
    run, checkpoint = resolve_target(run.id, tmp_path / "runs")
    results = evaluate_run(run, checkpoint, split="train", attempts=2)

    train = results["splits"]["train"]
    assert train["categories"]["all"]["n"] == 2 * env.num_instances  # 2 attempts x 3 objects
    assert set(train["instances"]) == {i.name for i in env.instances}
    near = train["closest"]["all"]  # how near the untrained policy came, per attempt
    assert near["n"] == 6 and 0 <= near["pos_p10"] <= near["pos_median"] < 2.0
    assert near["rot_median"] is not None and 0 <= near["rot_median"] <= np.pi
    # per attempt the smallest gap is at least the smallest D_hp / T_p, so are its quantiles
    t_p = config.reward.threshold_position
    assert near["gap_median"] >= near["pos_median"] / t_p * (1 - 1e-6) and near["gap_p10"] >= near[
        "pos_p10"
    ] / t_p * (1 - 1e-6)
    by_start = train["by_start"]  # the smoke preset's last stage is a 'full' placement
    assert set(by_start) <= set(env.start_sides) and sum(c["success"]["n"] for c in by_start.values()) == 6
    on_disk = json.loads((run.eval_dir / "results.json").read_text())
    assert on_disk["rollouts"] == ["rollouts/eval_train_000.mcap", "rollouts/eval_train_001.mcap"]
    for k, rel in enumerate(on_disk["rollouts"]):
        rec = read_recording(run.path / rel)
        inst = env.instances[[0, env.num_instances - 1][k]]  # recorded: instances spread over the list
        assert rec.metadata["object_instance"] == f"{inst.category}/{inst.name}"
        assert rec.metadata["run_id"] == run.id and rec.metadata["dataset_hash"]
        (episode,) = rec.episodes
        assert 1 <= len(episode.time) <= env.attempt_steps
        # the object body moves under physics: its recorded pose is the env's, not a constant
        obj = episode.frames.index("object")
        assert (
            np.all(np.isfinite(episode.body_pos)) and episode.body_pos[0, obj, 2] > config.robot.table_height
        )
        assert episode.sdf_points.shape[1:] == (10, 3) and episode.hold_points.shape[1:] == (6, 3)
        assert episode.targets[0]["kind"] == "explicit"
