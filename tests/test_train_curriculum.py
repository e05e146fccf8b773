"""The curriculum scheduler advances only when every instance passes its stage's threshold."""

import numpy as np
import pytest

from fcg.config import CurriculumConfig, StageConfig
from fcg.train.curriculum import CurriculumScheduler


def _config(**kw):
    stages = [
        StageConfig(name="near", placement="near", advance_success=0.5, min_episodes_per_instance=10),
        StageConfig(name="far", placement="far", advance_success=0.8, min_episodes_per_instance=10),
        StageConfig(name="full", placement="full", advance_success=1.0),
    ]
    return CurriculumConfig(stages=stages, window_episodes=kw.pop("window", 20), **kw)


def test_advances_only_when_every_instance_passes():
    s = CurriculumScheduler(_config(), num_instances=3)
    # two instances at 100 %, one at 40 %: no advance however many episodes
    for _ in range(5):
        assert not s.record(np.array([10, 10, 10]), np.array([10, 10, 4]))
    assert s.stage == 0
    # the weak instance improves to 50 % per update; its 20-episode window holds 4 + 5 (45 %)
    # after the first such update and 5 + 5 (50 %) after the second: then every instance passes
    advanced = [s.record(np.array([10, 10, 10]), np.array([10, 10, 5])) for _ in range(2)]
    assert advanced == [False, True]
    assert s.stage == 1 and s.stage_config.name == "far"
    # the window restarted: stage 1 is judged on its own episodes (>= 80 % each)
    assert not s.record(np.array([10, 10, 10]), np.array([9, 9, 7]))
    assert s.record(np.array([10, 10, 10]), np.array([9, 9, 9]))
    assert s.stage == 2
    # the last stage never advances
    assert not s.record(np.array([10, 10, 10]), np.array([10, 10, 10]))
    assert s.stage == 2


def test_needs_min_episodes_for_every_instance():
    s = CurriculumScheduler(_config(), num_instances=2)
    assert not s.record(np.array([9, 30]), np.array([9, 30]))  # instance 0 has only 9 < 10 episodes
    assert s.record(np.array([1, 0]), np.array([1, 0]))


def test_window_keeps_only_recent_episodes():
    s = CurriculumScheduler(_config(window=20), num_instances=1)
    for _ in range(4):
        s.record(np.array([10]), np.array([0]))  # many failures long ago
    assert s.stage == 0
    # the window holds the last 20 episodes (10 failures, 10 successes: 50 %), not all 50 (20 %)
    assert s.record(np.array([10]), np.array([10]))
    assert s.stage == 1


def test_disabled_curriculum_starts_at_full_difficulty_and_state_round_trips():
    s = CurriculumScheduler(_config(enabled=False), num_instances=2)
    assert s.stage == 2
    a = CurriculumScheduler(_config(), num_instances=2)
    a.record(np.array([5, 7]), np.array([3, 2]))
    b = CurriculumScheduler(_config(), num_instances=2)
    b.load_state_dict(a.state_dict())
    assert b.stage == a.stage and np.array_equal(b.window_counts(), a.window_counts())
    with pytest.raises(ValueError, match="instances"):
        CurriculumScheduler(_config(), num_instances=3).load_state_dict(a.state_dict())


def test_advance_instances_lets_a_fraction_pass_and_names_the_rest():
    """advance_instances < 1 (not the paper's rule): the stage passes once that fraction of the
    instances is at the threshold; the instances left behind are kept for the advance's log line."""
    stages = [
        StageConfig(name="near", placement="near", advance_success=0.5, min_episodes_per_instance=10,
                    advance_instances=0.75),
        StageConfig(name="full", placement="full"),
    ]  # fmt: skip
    s = CurriculumScheduler(CurriculumConfig(stages=stages, window_episodes=20), num_instances=4)
    # two of four at the threshold (50 %): below 0.75
    assert not s.record(np.array([10, 10, 10, 10]), np.array([10, 5, 0, 4]))
    # the fourth gets there, the third stays at 0 %: three of four pass; every instance still
    # needs its min_episodes_per_instance episodes, also the one left behind
    assert s.record(np.array([10, 10, 10, 10]), np.array([10, 5, 0, 10]))
    assert s.stage == 1 and s.advanced_without == [2]
    s = CurriculumScheduler(CurriculumConfig(stages=stages, window_episodes=20), num_instances=4)
    assert not s.record(np.array([10, 10, 0, 10]), np.array([10, 10, 0, 10]))  # instance 2 unseen
    with pytest.raises(ValueError, match="advance_instances"):
        StageConfig(name="x", placement="near", advance_instances=0)
