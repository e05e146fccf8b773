"""Bad configuration files and overrides: one-line errors naming the file/key, exit code 2.

Every file under tests/data/bad/configs/ must be refused; property-based tests check that no
override string crashes the parser with anything but a ConfigError.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fcg.config import Config, load_config, parse_override
from fcg.errors import ConfigError

BAD = sorted((Path(__file__).parent / "data" / "bad" / "configs").glob("*.yaml"))


def test_corpus_is_not_empty():
    assert len(BAD) >= 10


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_config_file_is_refused_naming_the_file(path):
    with pytest.raises(ConfigError) as err:
        load_config("smoke", config_file=path)
    assert path.name in str(err.value)


@pytest.mark.parametrize("path", BAD[:4], ids=[p.stem for p in BAD[:4]])
def test_cli_reports_one_line_and_exit_2(path, tmp_path):
    exe = Path(sys.executable).parent / "fcg"
    res = subprocess.run(
        [exe, "train", "--dry-run", "--config", str(path)],
        capture_output=True, text=True, timeout=60, cwd=tmp_path, env=dict(os.environ, COLUMNS="200"),
    )  # fmt: skip
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and path.name in lines[0]
    assert not list(tmp_path.iterdir()), "a refused config must not write anything"


_key = st.lists(
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz_.", min_size=1, max_size=12), min_size=1, max_size=4
)
_value = st.one_of(st.integers(), st.floats(allow_nan=True), st.booleans(), st.text(max_size=20))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=_key, value=_value)
def test_overrides_never_crash_unexpectedly(key, value):
    text = ".".join(key) + "=" + str(value)
    try:
        config = load_config("smoke", [text])
    except ConfigError as exc:
        assert str(exc)  # a message, never an empty error
    else:
        assert isinstance(config, Config)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_parse_override_total(text):
    try:
        path, _ = parse_override(text)
    except ConfigError:
        return
    assert all(path) and "=" in text


@settings(max_examples=50, deadline=None)
@given(n=st.integers(min_value=1, max_value=1 << 20), mb=st.sampled_from([1, 2, 4, 8]))
def test_valid_env_counts_are_accepted_or_explained(n, mb):
    try:
        config = load_config("smoke", [f"ppo.num_envs={n}", f"ppo.num_minibatches={mb}"])
    except ConfigError as exc:
        assert "divisible" in str(exc)
    else:
        assert config.ppo.num_envs == n
