"""Every policy committed under runs/ still loads with this code: its config validates and its
checkpoint fits the network that config builds (what `fcg eval` and `fcg view` on a CPU need).
A change to the config schema, the network or the observation that would strand them fails here."""

from pathlib import Path

import jax
import pytest

from fcg.env.env import ACTION_SIZE
from fcg.env.observations import obs_size, privileged_obs_size
from fcg.runs.registry import Registry
from fcg.train import ppo
from fcg.train.checkpoint import list_checkpoints, load_checkpoint

RUNS = Path(__file__).resolve().parents[1] / "runs"
COMMITTED = sorted(p.parent.name for p in RUNS.glob("*/config.yaml"))


def test_the_repository_commits_policies_of_both_representations():
    representations = {Registry(RUNS).get(run_id).config().env.representation for run_id in COMMITTED}
    assert representations == {"explicit", "constraint"}, COMMITTED


@pytest.mark.parametrize("run_id", COMMITTED)
def test_committed_policy_loads(run_id):
    run = Registry(RUNS).get(run_id)
    config = run.config()
    (checkpoint,) = list_checkpoints(run.checkpoints)  # an export holds exactly one
    rep = config.env.representation
    template = jax.eval_shape(
        lambda: ppo.init_train_state(
            jax.random.PRNGKey(0), obs_size(rep), privileged_obs_size(rep), ACTION_SIZE, config.ppo
        )
    )
    _, meta = load_checkpoint(checkpoint, template)
    assert meta["optimiser_state"] == "dropped by fcg runs export"
    assert run.meta()["name"] and run.meta().get("dataset_hash"), run.path
