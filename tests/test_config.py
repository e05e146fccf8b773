"""Configuration: presets, validation errors that name key/value/closest key, dotted overrides."""

import re

import pytest
import yaml

from fcg.config import (
    Config,
    diff_configs,
    load_config,
    load_config_file,
    parse_override,
    preset_names,
    to_yaml,
    with_overrides,
)
from fcg.errors import ConfigError


@pytest.mark.parametrize("preset", preset_names())
def test_every_preset_resolves(preset):
    config = load_config(preset)
    assert isinstance(config, Config) and config.preset == preset


def test_paper_presets_carry_the_papers_constants():
    explicit = load_config("paper-explicit")
    constraint = load_config("paper-constraint")
    assert explicit.env.representation == "explicit" and len(explicit.curriculum.stages) == 2
    assert constraint.env.representation == "constraint" and len(constraint.curriculum.stages) == 3
    # r_man off until the full stage in both (the paper's first stage, split in two for the constraint)
    assert [s.disabled_terms for s in explicit.curriculum.stages] == [["r_man"], []]
    assert [s.disabled_terms for s in constraint.curriculum.stages] == [["r_man"], ["r_man"], []]
    assert explicit.ppo.gamma == 0.95 and explicit.ppo.hidden_sizes == [512, 256, 128]
    assert explicit.ppo.num_envs == 16384
    scales = explicit.reward.scales
    assert (scales["r_T"], scales["r_orient"], scales["r_hold"], scales["r_reach"]) == (5000, 500, 25, 1)
    assert explicit.env.noise.position_sigma == 0.003 and explicit.env.noise.rotation_sigma_deg == 5
    assert explicit.env.mass.mean == {"drill": 1.4, "spray_bottle": 0.5, "mug": 0.3}


@pytest.mark.parametrize(
    "text, path, value",
    [
        ("ppo.num_envs=4096", ["ppo", "num_envs"], 4096),
        ("ppo.learning_rate=1e-3", ["ppo", "learning_rate"], 1e-3),
        ("env.noise.enabled=false", ["env", "noise", "enabled"], False),
        ("ppo.hidden_sizes=[64, 32]", ["ppo", "hidden_sizes"], [64, 32]),
        ("dataset.name=my-set", ["dataset", "name"], "my-set"),
        ("reward.disabled=[r_hold]", ["reward", "disabled"], ["r_hold"]),
    ],
)
def test_parse_override(text, path, value):
    assert parse_override(text) == (path, value)


@pytest.mark.parametrize("bad", ["ppo.num_envs", "=3", "ppo..num_envs=3"])
def test_parse_override_rejects_malformed(bad):
    with pytest.raises(ConfigError):
        parse_override(bad)


def test_override_applies_and_keeps_the_rest():
    config = load_config("smoke", ["ppo.num_envs=128", "reward.scales.r_hold=3"])
    assert config.ppo.num_envs == 128
    assert config.reward.scales["r_hold"] == 3
    assert config.reward.scales["r_T"] == 5000  # a partial mapping changes only what it names


def test_unknown_key_names_key_value_and_closest():
    with pytest.raises(ConfigError) as err:
        load_config("smoke", ["ppo.num_envz=4096"])
    msg = str(err.value)
    assert "ppo.num_envz" in msg and "4096" in msg and "ppo.num_envs" in msg


def test_unknown_section_names_closest():
    with pytest.raises(ConfigError) as err:
        load_config("smoke", ["rewrad.scales.r_T=1"])
    assert "rewrad" in str(err.value) and "'reward'" in str(err.value)


def test_unknown_nested_dict_key_names_closest():
    with pytest.raises(ConfigError) as err:
        load_config("smoke", ["reward.scales.r_hlod=3"])
    assert "r_hlod" in str(err.value) and "reward.scales.r_hold" in str(err.value)


def test_wrong_type_is_named():
    with pytest.raises(ConfigError) as err:
        load_config("smoke", ["ppo.num_envs=many"])
    msg = str(err.value)
    assert "ppo.num_envs" in msg and "many" in msg


@pytest.mark.parametrize(
    "override, key",
    [
        ("ppo.num_envs=-4", "ppo.num_envs"),
        ("ppo.gamma=1.5", "ppo.gamma"),
        ("env.init.p_upright=0.9", "env.init"),  # probabilities no longer sum to 1
        ("env.mass.mean.mug=0.1", "env.mass"),  # clipped Gaussian reaches a negative mass
        ("dataset.train_per_category=20", "dataset"),
        ("ppo.num_minibatches=7", "ppo"),  # batch not divisible
    ],
)
def test_out_of_range_value_is_named(override, key):
    with pytest.raises(ConfigError) as err:
        load_config("smoke", [override])
    assert key in str(err.value)


def test_setting_into_a_value_is_an_error():
    with pytest.raises(ConfigError, match="not a section"):
        load_config("smoke", ["ppo.num_envs.x=3"])


def test_an_indexed_override_sets_one_stage_and_keeps_the_rest():
    """``curriculum.stages.N.key=value`` edits the preset's stage N (or the default list's) field
    by field; the other stages and fields stay."""
    base = load_config("paper-constraint").curriculum.stages
    stages = load_config("paper-constraint", ["curriculum.stages.0.end_when_tipped=true"]).curriculum.stages
    assert stages[0].end_when_tipped and not base[0].end_when_tipped
    assert stages[0].model_copy(update={"end_when_tipped": False}) == base[0] and stages[1:] == base[1:]
    default = load_config("smoke", ["curriculum.stages.1.max_tilt=0.2"]).curriculum.stages
    assert default[1].max_tilt == pytest.approx(0.2) and default[0].max_tilt is None


@pytest.mark.parametrize(
    "override, message",
    [
        ("curriculum.stages.3.max_tilt=0.2", "has 3 items"),
        ("curriculum.stages.first.max_tilt=0.2", "list of sections"),
        ("curriculum.stages.0=3", "list of sections"),
        ("curriculum.stages.0.max_tlt=0.2", "closest valid key: 'curriculum.stages.0.max_tilt'"),
        ("curriculum.stages.1.end_when_tipped=true", "end_when_tipped needs max_tilt"),
    ],
)
def test_a_bad_indexed_override_is_named(override, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config("paper-constraint", [override])


def test_unknown_preset_suggests_closest():
    with pytest.raises(ConfigError, match="paper-explicit"):
        load_config("paper-explicitt")


def test_config_file_layer_and_errors_name_the_file(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("ppo:\n  num_envs: 32\n")
    assert load_config("smoke", config_file=good).ppo.num_envs == 32
    bad = tmp_path / "bad.yaml"
    bad.write_text("ppo:\n  num_envs: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_config("smoke", config_file=bad)
    typo = tmp_path / "typo.yaml"
    typo.write_text("ppo:\n  lerning_rate: 0.1\n")
    with pytest.raises(ConfigError) as err:
        load_config("smoke", config_file=typo)
    assert "typo.yaml" in str(err.value) and "ppo.learning_rate" in str(err.value)


def test_resolved_yaml_round_trips(tmp_path):
    config = load_config("paper-constraint", ["seed=7"])
    path = tmp_path / "config.yaml"
    path.write_text(to_yaml(config))
    assert load_config_file(path) == config
    assert yaml.safe_load(path.read_text())["seed"] == 7


def test_diff_configs_lists_changed_keys():
    base = load_config("smoke")
    changed = load_config("smoke", ["ppo.num_envs=128", "env.noise.enabled=false"])
    keys = {k for k, _, _ in diff_configs(base, changed)}
    assert keys == {"ppo.num_envs", "env.noise.enabled"}


def test_override_order_does_not_matter():
    a = load_config("smoke", ["dataset.train_per_category=5", "dataset.instances_per_category=6"])
    b = load_config("smoke", ["dataset.instances_per_category=6", "dataset.train_per_category=5"])
    assert a == b and a.dataset.train_per_category == 5


@pytest.mark.parametrize(
    "sets, smallest",
    [(["env.max_geom_pairs=8"], 10), (["robot.palm_collision=capsules", "env.max_geom_pairs=12"], 15)],
)
def test_pair_cap_below_the_hand_capsules_is_refused(sets, smallest):
    with pytest.raises(ConfigError, match=f"would cull touching hand geoms.*use >= {smallest} or -1"):
        load_config("smoke", sets)
    load_config("smoke", [*sets[:-1], f"env.max_geom_pairs={smallest}"])
    load_config("smoke", [*sets[:-1], "env.max_geom_pairs=-1"])


def test_with_overrides_changes_a_copy_and_validates():
    """``fcg eval --set``: a run's resolved config under another setting, the run's own untouched;
    a bad key or value is the same error as for ``fcg train --set``."""
    config = load_config("paper-explicit", ["env.substeps=2"])
    changed = with_overrides(config, ["env.substeps=4", "curriculum.stages.0.max_tilt=0.2"])
    assert (changed.env.substeps, changed.curriculum.stages[0].max_tilt) == (4, 0.2)
    assert config.env.substeps == 2 and config.curriculum.stages[0].max_tilt != 0.2
    assert diff_configs(config, changed) == diff_configs(config, with_overrides(changed, []))
    with pytest.raises(ConfigError, match="closest valid key: 'env.substeps'"):
        with_overrides(config, ["env.substepz=4"])
    with pytest.raises(ConfigError, match="env.substeps"):
        with_overrides(config, ["env.substeps=-1"])
