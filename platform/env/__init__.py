"""The batched MJX env (``env.py``) and its pure pieces (math, sdf, rewards, observations, noise).

``make_env`` is the trainer's entry point (docs/architecture.md, "What the trainer and the
evaluation need from the env"); importing this package stays cheap: the env module loads on call.
"""

from __future__ import annotations


def make_env(config, num_envs: int, mode: str = "train"):
    """The MJX env over the configured dataset split, batched over ``num_envs``.

    ``mode='train'`` uses ``env.split``; ``mode='eval'`` (the paper's protocol: slot ``i`` holds
    instance ``i % num_instances``, the explicit representation's close-and-lift test; docs/env.md)
    uses ``eval.split``.
    """
    from fcg.dataset_tools.paths import dataset_root
    from fcg.env.env import Env, load_split
    from fcg.errors import FcgError

    if mode not in ("train", "eval"):
        raise FcgError(f"env mode '{mode}': use 'train' or 'eval'")
    root = dataset_root(config.dataset)
    if not root.is_dir():
        raise FcgError(f"{root}: no dataset there; bake it with `fcg dataset bake --preset {config.preset}`")
    split = config.eval.split if mode == "eval" else config.env.split
    return Env(config, load_split(root, split, tuple(config.dataset.categories)), num_envs, mode=mode)
