"""The paper's two ablations as named sweeps: variants x seeds, each variant one run group.

- ``curriculum``: the curriculum on vs. off (off trains at the last stage's full difficulty and
  full reward from the start; SPEC.md "curriculum on/off").
- ``reward``: the full reward vs. without r_reach, r_hold, r_orient, and without the whole r_man
  (``reward.disabled``; SPEC.md "full reward vs. without ...").

Groups are named ``<prefix>-<variant>`` so ``fcg runs compare --group ...`` draws each variant as
a mean with its 95 % band over seeds, as in the paper's figures.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcg.errors import ConfigError

SWEEPS: dict[str, dict[str, list[str]]] = {
    "curriculum": {
        "on": [],
        "off": ["curriculum.enabled=false"],
    },
    "reward": {
        "full": [],
        "no-r_reach": ["reward.disabled=[r_reach]"],
        "no-r_hold": ["reward.disabled=[r_hold]"],
        "no-r_orient": ["reward.disabled=[r_orient]"],
        "no-r_man": ["reward.disabled=[r_man]"],
    },
}


@dataclass(frozen=True)
class SweepItem:
    group: str
    variant: str
    seed: int
    overrides: list[str]

    @property
    def run_name(self) -> str:
        return f"{self.group}-s{self.seed}"


def plan_sweep(
    name: str, preset: str, overrides: list[str], seeds: int, first_seed: int = 0, prefix: str | None = None
) -> list[SweepItem]:
    """All (variant, seed) runs of a sweep, seed-major so that every variant gets its first seed
    before any gets its second (a sweep cut short still compares all variants)."""
    from fcg.config import load_config

    if name not in SWEEPS:
        raise ConfigError(f"unknown sweep '{name}' (valid: {', '.join(SWEEPS)})")
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    items = []
    for i in range(seeds):
        seed = first_seed + i
        for variant, variant_sets in SWEEPS[name].items():
            sets = [*overrides, *variant_sets, f"seed={seed}"]
            load_config(preset, sets)  # a bad override fails before anything trains
            items.append(SweepItem(f"{prefix or name}-{variant}", variant, seed, sets))
    return items
