"""The batched MJX env (``env.py``) and its pure pieces (math, sdf, rewards, observations, noise).

``make_env`` is the trainer's entry point (docs/architecture.md, "What the trainer and the
evaluation need from the env"); importing this package stays cheap: the env module loads on call.
"""

from __future__ import annotations


def make_env(config, num_envs: int, mode: str = "train"):
    """The MJX env over the configured dataset split, batched over ``num_envs``.

    ``mode='eval'`` (the paper's protocol: fixed instance per slot, the explicit representation's
    close-and-lift test) is not built into the env yet, and says so instead of evaluating
    something else.
    """
    from fcg.dataset_tools.paths import dataset_root
    from fcg.env.env import Env, load_split
    from fcg.errors import FcgError

    if mode != "train":
        raise FcgError(
            f"env mode '{mode}': the MJX env has no evaluation mode yet (fixed instance per slot, "
            "close-and-lift test); evaluate the toy task with --preset toy"
        )
    root = dataset_root(config.dataset)
    if not root.is_dir():
        raise FcgError(f"{root}: no dataset there; bake it with `fcg dataset bake --preset {config.preset}`")
    return Env(config, load_split(root, config.env.split, tuple(config.dataset.categories)), num_envs)
