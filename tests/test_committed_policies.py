"""Every policy committed under runs/ still loads with this code: its config validates and its
checkpoint fits the network that config builds (what `fcg eval` and `fcg view` on a CPU need).
A change to the config schema, the network or the observation that would strand them fails here."""

import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from fcg.env.env import ACTION_SIZE
from fcg.env.observations import obs_size, privileged_obs_size
from fcg.evaluate.evaluate import load_policy_state
from fcg.runs.registry import Registry
from fcg.train.checkpoint import list_checkpoints

REPO = Path(__file__).resolve().parents[1]
RUNS = REPO / "runs"
# the runs .gitignore lets in (runs/README.md: "`.gitignore` names them"), not every folder under
# runs/: `make demo` writes its own run there, and a newcomer runs the tests after it
COMMITTED = sorted(re.findall(r"^!/runs/([^/\s]+)/$", (REPO / ".gitignore").read_text(), re.MULTILINE))


def test_every_committed_run_is_there():
    assert COMMITTED and all((RUNS / run_id / "config.yaml").is_file() for run_id in COMMITTED), COMMITTED


def test_the_repository_commits_policies_of_both_representations():
    representations = {Registry(RUNS).get(run_id).config().env.representation for run_id in COMMITTED}
    assert representations == {"explicit", "constraint"}, COMMITTED


@pytest.mark.parametrize("run_id", COMMITTED)
def test_committed_policy_loads(run_id):
    run = Registry(RUNS).get(run_id)
    config = run.config()
    (checkpoint,) = list_checkpoints(run.checkpoints)  # an export holds exactly one
    rep = config.env.representation
    # eval's own loader, given the env's sizes without building the env (no baked dataset needed)
    sizes = SimpleNamespace(
        obs_size=obs_size(rep), privileged_obs_size=privileged_obs_size(rep), action_size=ACTION_SIZE
    )
    _, meta = load_policy_state(config, sizes, checkpoint)
    assert meta["optimiser_state"] == "dropped by fcg runs export"
    assert run.meta()["name"] and run.meta().get("dataset_hash"), run.path
