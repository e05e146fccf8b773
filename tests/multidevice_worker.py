"""Runs training scenarios in a process of its own with several XLA host devices (the device count
is fixed when JAX starts its backend, so the pytest process cannot change it).

``python tests/multidevice_worker.py SPEC.json OUT.json``: SPEC holds ``preset``, ``sets`` (overrides),
``config_file`` (YAML layered over the preset, or null) and ``runs``: ``{name: [[devices, stop_after_updates or null], ...]}``, the processes of one run
in order (the first starts it, the others resume it). OUT gets, per run, the last part's step
counters, stage, logged metrics and checkpoint path. Started by tests/test_train_multidevice.py
with ``XLA_FLAGS=... --xla_force_host_platform_device_count=N``.
"""

import json
import sys

import jax

import fcg  # noqa: F401  (the CPU XLA flag, before JAX starts)
from fcg.config import load_config
from fcg.runs.registry import Registry
from fcg.train.trainer import train


def main(spec_path: str, out_path: str) -> None:
    spec = json.loads(open(spec_path).read())
    config = load_config(spec["preset"], spec["sets"], spec.get("config_file"))
    registry = Registry(config.logging.runs_root)
    out = {"local_devices": len(jax.local_devices())}
    for name, parts in spec["runs"].items():
        run = registry.create(config, name=name)
        for i, (devices, stop_after) in enumerate(parts):
            result = train(run, config, resume=i > 0, stop_after_updates=stop_after, show_progress=False,
                           devices=devices)  # fmt: skip
        out[name] = {
            "updates": result.updates, "env_steps": result.env_steps, "stage": result.stage,
            "metrics": result.last_metrics, "checkpoint": str(result.checkpoint),
            "devices_meta": run.meta().get("devices"),
        }  # fmt: skip
    with open(out_path, "w") as handle:
        json.dump(out, handle)


if __name__ == "__main__":
    main(*sys.argv[1:])
