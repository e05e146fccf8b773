"""PPO in plain JAX: one jitted function does a whole update (rollout, GAE, minibatch epochs).

The shape follows PureJaxRL (rollout with ``lax.scan``, the whole update under one ``jit``); the
algorithmic details follow rl_games, which the paper used through Mosbach et al. 2022:

- diagonal Gaussian policy with a state-independent log-std, a separate critic (which may see
  the env's ``privileged_obs``), actions clipped to [-1, 1] only when sent to the env;
- GAE with time-out bootstrapping: a truncated step's reward gets ``gamma * V(final state)``
  added, from the env's ``info['final_privileged_obs']`` / ``final_obs`` (the observation before
  the auto-reset); without those keys, rl_games' ``value_bootstrap`` approximation V(s_t);
- clipped surrogate, clipped value loss ``value_coef * 0.5 * max(sq, sq_clipped)``, entropy bonus,
  bounds loss on action means beyond +-1.1, advantages normalised over the whole batch;
- Adam (eps 1e-8) after global-norm gradient clipping; the adaptive schedule changes the
  learning rate after each mini-epoch from that epoch's mean KL (rl_games' ``standard`` schedule
  type): /1.5 above 2 x target, x1.5 below target / 2, kept within [1e-6, 1e-2];
- observations normalised with running statistics (Welford/Chan merge of batch moments) that
  live in the training state and are updated with the rollout *after* its SGD epochs, so the
  policy ratio starts at exactly 1 in the first epoch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from fcg.config import PPOConfig
from fcg.errors import ConfigError

LR_MIN, LR_MAX = 1e-6, 1e-2  # rl_games AdaptiveScheduler bounds
LR_FACTOR = 1.5  # rl_games AdaptiveScheduler step
BOUND = 1.1  # rl_games bounds loss soft bound on action means
ACTIVATIONS = {"elu": jax.nn.elu, "relu": jax.nn.relu, "tanh": jnp.tanh}


# --------------------------------------------------------------------------- running statistics


class RunningStats(NamedTuple):
    """Count, mean and sum of squared deviations (M2) of everything seen so far."""

    count: jax.Array
    mean: jax.Array
    m2: jax.Array


def stats_init(size: int) -> RunningStats:
    return RunningStats(
        jnp.zeros((), jnp.float32), jnp.zeros(size, jnp.float32), jnp.zeros(size, jnp.float32)
    )


def stats_update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge a batch ``[n, size]`` into the statistics (Chan et al.'s parallel Welford update)."""
    n = jnp.asarray(batch.shape[0], jnp.float32)
    batch_mean = batch.mean(axis=0)
    batch_m2 = ((batch - batch_mean) ** 2).sum(axis=0)
    total = stats.count + n
    delta = batch_mean - stats.mean
    mean = stats.mean + delta * (n / total)
    m2 = stats.m2 + batch_m2 + delta**2 * (stats.count * n / total)
    return RunningStats(total, mean, m2)


def stats_std(stats: RunningStats) -> jax.Array:
    """sqrt(population variance + 1e-5), rl_games' RunningMeanStd epsilon (a constant input must
    not blow up)."""
    var = stats.m2 / jnp.maximum(stats.count, 1.0)
    return jnp.sqrt(var + 1e-5)


def _moments(stats: RunningStats) -> tuple[jax.Array, jax.Array]:
    """(mean, std), or (0, 1) before any data was seen."""
    seen = stats.count > 0
    return jnp.where(seen, stats.mean, 0.0), jnp.where(seen, stats_std(stats), 1.0)


def standardize(stats: RunningStats, x: jax.Array) -> jax.Array:
    mean, std = _moments(stats)
    return (x - mean) / std


def destandardize(stats: RunningStats, x: jax.Array) -> jax.Array:
    mean, std = _moments(stats)
    return x * std + mean


def normalize(stats: RunningStats, x: jax.Array, clip: float) -> jax.Array:
    """``(x - mean) / std`` clipped to +-clip; the identity before any data was seen."""
    return jnp.clip(standardize(stats, x), -clip, clip)


# --------------------------------------------------------------------------- networks


def mlp_init(rng: jax.Array, sizes: list[int]) -> list[dict[str, jax.Array]]:
    """Dense layers with PyTorch's default init (U(+-1/sqrt(fan_in)) for W and b), as rl_games uses."""
    layers = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
        rng, kw, kb = jax.random.split(rng, 3)
        bound = 1.0 / math.sqrt(fan_in)
        layers.append(
            {
                "w": jax.random.uniform(kw, (fan_in, fan_out), minval=-bound, maxval=bound),
                "b": jax.random.uniform(kb, (fan_out,), minval=-bound, maxval=bound),
            }
        )
    return layers


def mlp_apply(layers: list[dict[str, jax.Array]], x: jax.Array, activation: Callable) -> jax.Array:
    for layer in layers[:-1]:
        x = activation(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def init_params(
    rng: jax.Array, obs_size: int, critic_obs_size: int, action_size: int, cfg: PPOConfig
) -> dict:
    k_actor, k_critic = jax.random.split(rng)
    critic_hidden = cfg.critic_hidden_sizes if cfg.critic_hidden_sizes is not None else cfg.hidden_sizes
    actor = mlp_init(k_actor, [obs_size, *cfg.hidden_sizes, action_size])
    if cfg.actor_output_scale != 1.0:
        last = actor[-1]
        actor[-1] = {"w": last["w"] * cfg.actor_output_scale, "b": jnp.zeros_like(last["b"])}
    log_std = jnp.asarray(cfg.init_log_std, jnp.float32)
    if log_std.ndim and log_std.shape != (action_size,):
        raise ConfigError(
            f"ppo.init_log_std has {log_std.shape[0]} values; the env's actions have {action_size}"
        )
    return {
        "actor": actor,
        "log_std": jnp.broadcast_to(log_std, (action_size,)),
        "critic": mlp_init(k_critic, [critic_obs_size, *critic_hidden, 1]),
    }


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, x: jax.Array) -> jax.Array:
    z = (x - mean) * jnp.exp(-log_std)
    return (-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    return (log_std + 0.5 * math.log(2 * math.pi * math.e)).sum(-1)


def gaussian_kl(
    mean_p: jax.Array, log_std_p: jax.Array, mean_q: jax.Array, log_std_q: jax.Array
) -> jax.Array:
    """KL(p || q) of diagonal Gaussians, summed over action dimensions."""
    var_p, var_q = jnp.exp(2 * log_std_p), jnp.exp(2 * log_std_q)
    return (log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5).sum(-1)


# --------------------------------------------------------------------------- training state


class TrainState(NamedTuple):
    """Everything a checkpoint must hold to continue learning (env state is not part of it)."""

    params: dict
    opt_state: Any
    obs_stats: RunningStats
    critic_stats: RunningStats
    value_stats: RunningStats  # of the value targets (returns), when ppo.normalize_values
    lr: jax.Array
    rng: jax.Array


def make_optimizer(cfg: PPOConfig) -> optax.GradientTransformation:
    """Clip by global norm, then Adam's scaling; the (changing) learning rate is applied by hand."""
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.scale_by_adam(eps=1e-8))


def init_train_state(
    rng: jax.Array, obs_size: int, critic_obs_size: int, action_size: int, cfg: PPOConfig
) -> TrainState:
    k_params, k_state = jax.random.split(rng)
    params = init_params(k_params, obs_size, critic_obs_size, action_size, cfg)
    return TrainState(
        params=params,
        opt_state=make_optimizer(cfg).init(params),
        obs_stats=stats_init(obs_size),
        critic_stats=stats_init(critic_obs_size),
        value_stats=stats_init(1),
        lr=jnp.asarray(cfg.learning_rate, jnp.float32),
        rng=k_state,
    )


class Policy(NamedTuple):
    """Pure functions the trainer and the evaluation share.

    ``actor_mean(params, obs_stats, obs)``; ``value_output(params, critic_stats, critic_obs)`` is
    the critic's raw output (in standardised units when ``normalize_values``);
    ``value(params, critic_stats, value_stats, critic_obs)`` the value in return units.
    """

    actor_mean: Callable
    value_output: Callable
    value: Callable


def make_policy(cfg: PPOConfig) -> Policy:
    act = ACTIVATIONS[cfg.activation]

    def prep(stats: RunningStats, x: jax.Array) -> jax.Array:
        return normalize(stats, x, cfg.clip_observations) if cfg.normalize_observations else x

    def actor_mean(params: dict, obs_stats: RunningStats, obs: jax.Array) -> jax.Array:
        return mlp_apply(params["actor"], prep(obs_stats, obs), act)

    def value_output(params: dict, critic_stats: RunningStats, critic_obs: jax.Array) -> jax.Array:
        return mlp_apply(params["critic"], prep(critic_stats, critic_obs), act)[..., 0]

    def value(params: dict, critic_stats: RunningStats, value_stats: RunningStats, critic_obs: jax.Array):
        out = value_output(params, critic_stats, critic_obs)
        return destandardize(value_stats, out[..., None])[..., 0] if cfg.normalize_values else out

    return Policy(actor_mean, value_output, value)


# --------------------------------------------------------------------------- rollout data and losses


class Batch(NamedTuple):
    """One transition per entry (leading axes ``[T, N]`` in a rollout, flat in a minibatch)."""

    obs: jax.Array
    critic_obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    value: jax.Array
    advantage: jax.Array
    target: jax.Array


def gae(rewards, values, dones, truncated, last_value, gamma: float, lam: float, bootstrap=None):
    """Advantages and value targets over a ``[T, N]`` rollout.

    ``dones`` ends an episode (terminal or truncated); a truncated step's reward gets
    ``gamma * bootstrap`` added, so cutting an episode at the time limit does not look like
    reaching a terminal state. ``bootstrap`` is the value of the truncated episode's last state
    (from the env's ``final_*obs``); without it, ``values`` (the state the last action was taken
    in), as rl_games' value_bootstrap does.
    """
    bootstrap = values if bootstrap is None else bootstrap
    rewards = rewards + gamma * bootstrap * truncated
    not_done = 1.0 - dones.astype(jnp.float32)

    def backward(carry, xs):
        next_adv, next_value = carry
        reward, value, nd = xs
        delta = reward + gamma * next_value * nd - value
        adv = delta + gamma * lam * nd * next_adv
        return (adv, value), adv

    _, advantages = jax.lax.scan(
        backward, (jnp.zeros_like(last_value), last_value), (rewards, values, not_done), reverse=True
    )
    return advantages, advantages + values


def ppo_loss(params: dict, batch: Batch, old_log_std, state: TrainState, policy: Policy, cfg: PPOConfig):
    """The rl_games PPO loss on one minibatch; returns (loss, dict of its parts).

    ``old_log_std`` is the behaviour policy's (state-independent) log-std; the reported KL is
    KL(new || old) as rl_games computes it, used by the adaptive learning rate. ``state`` gives
    the normalisers the rollout used. With ``normalize_values`` the value loss and its clipping
    work in standardised units (rl_games' ``normalize_value``), so ``clip_eps`` means the same at
    any reward scale.
    """
    mean = policy.actor_mean(params, state.obs_stats, batch.obs)
    log_std = params["log_std"]
    log_prob = gaussian_log_prob(mean, log_std, batch.action)
    ratio = jnp.exp(log_prob - batch.log_prob)
    adv = batch.advantage
    pg_loss = jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps)).mean()
    value = policy.value_output(params, state.critic_stats, batch.critic_obs)
    if cfg.normalize_values:
        unit = lambda x: standardize(state.value_stats, x[..., None])[..., 0]  # noqa: E731
        target, old_value = unit(batch.target), unit(batch.value)
    else:
        target, old_value = batch.target, batch.value
    sq = (value - target) ** 2
    if cfg.value_clip:
        clipped = old_value + jnp.clip(value - old_value, -cfg.clip_eps, cfg.clip_eps)
        sq = jnp.maximum(sq, (clipped - target) ** 2)
    value_loss = sq.mean()
    entropy = gaussian_entropy(log_std)
    bounds = (jnp.maximum(mean - BOUND, 0) ** 2 + jnp.maximum(-BOUND - mean, 0) ** 2).sum(-1).mean()
    loss = (
        pg_loss
        + cfg.value_coef * 0.5 * value_loss
        - cfg.entropy_coef * entropy
        + cfg.bounds_loss_coef * bounds
    )
    kl = gaussian_kl(
        jax.lax.stop_gradient(mean), jax.lax.stop_gradient(log_std), batch.mean, old_log_std
    ).mean()
    parts = {
        "loss/total": loss, "loss/policy": pg_loss, "loss/value": value_loss, "loss/entropy": entropy,
        "loss/bounds": bounds, "loss/kl": kl,
        "loss/clip_fraction": (jnp.abs(ratio - 1) > cfg.clip_eps).astype(jnp.float32).mean(),
    }  # fmt: skip
    return loss, parts


def adapt_lr(lr: jax.Array, kl: jax.Array, kl_target: float) -> jax.Array:
    """rl_games' AdaptiveScheduler: /1.5 when KL > 2 x target, x1.5 when KL < target / 2."""
    lr = jnp.where(kl > 2 * kl_target, jnp.maximum(lr / LR_FACTOR, LR_MIN), lr)
    return jnp.where(kl < 0.5 * kl_target, jnp.minimum(lr * LR_FACTOR, LR_MAX), lr)


def sgd_epochs(
    state: TrainState, batch: Batch, policy: Policy, cfg: PPOConfig, progress: jax.Array, layout=None
):
    """``update_epochs`` passes of minibatch Adam steps over a flat batch; returns the new state
    and the mean of every loss part over the last epoch. ``layout`` (a ``devices.BatchLayout``)
    splits each minibatch over the devices of a mesh; None: one device."""
    optimizer = make_optimizer(cfg)
    n = batch.obs.shape[0]
    mb = n // cfg.num_minibatches
    old_log_std = state.params["log_std"]
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)
    if cfg.lr_schedule == "linear":
        state = state._replace(lr=jnp.asarray(cfg.learning_rate * (1.0 - progress), jnp.float32))
    elif cfg.lr_schedule == "constant":
        state = state._replace(lr=jnp.asarray(cfg.learning_rate, jnp.float32))

    def minibatch_step(carry, minibatch):
        params, opt_state, lr = carry
        (_, parts), grads = grad_fn(params, minibatch, old_log_std, state, policy, cfg)
        parts["loss/grad_norm"] = optax.tree.norm(grads)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        params = jax.tree.map(lambda p, u: p - lr * u, params, updates)
        return (params, opt_state, lr), parts

    def epoch(carry, rng):
        params, opt_state, lr = carry
        perm = jax.random.permutation(rng, n)
        shuffled = jax.tree.map(lambda x: x[perm].reshape(cfg.num_minibatches, mb, *x.shape[1:]), batch)
        if layout is not None:
            shuffled = layout.split_minibatches(shuffled)
        (params, opt_state, lr), parts = jax.lax.scan(minibatch_step, (params, opt_state, lr), shuffled)
        parts = jax.tree.map(jnp.mean, parts)
        if cfg.lr_schedule == "adaptive":
            lr = adapt_lr(lr, parts["loss/kl"], cfg.kl_target)
        return (params, opt_state, lr), parts

    rng, k_epochs = jax.random.split(state.rng)
    (params, opt_state, lr), parts = jax.lax.scan(
        epoch, (state.params, state.opt_state, state.lr), jax.random.split(k_epochs, cfg.update_epochs)
    )
    parts = jax.tree.map(lambda x: x[-1], parts)
    return state._replace(params=params, opt_state=opt_state, lr=lr, rng=rng), parts


# --------------------------------------------------------------------------- the jitted update


class RolloutCarry(NamedTuple):
    """What persists between updates besides the learner: env state and episode accumulators.

    ``counted``: the env's current episode enters the episode statistics (success, return, length,
    the curriculum's windows). An env's first episode after :func:`start_carry` does not: every env
    began it at the same step, so the first rollouts would see only the episodes that ended early,
    the successful ones (GPU run 3's resumes logged 41-96 % success for a policy at 1.5-15 %).
    Nor does an episode in flight when :func:`set_stage` moves the curriculum on."""

    env_state: Any
    episode_return: jax.Array
    episode_length: jax.Array
    counted: jax.Array


def critic_input(env_state, privileged: bool) -> jax.Array:
    return env_state.privileged_obs if privileged else env_state.obs


def final_critic_input(env_state, privileged: bool) -> jax.Array | None:
    """The critic's view of the state that ended each episode this step (before the auto-reset),
    if the env reports it in ``info['final_privileged_obs']`` / ``info['final_obs']``."""
    key = "final_privileged_obs" if privileged else "final_obs"
    return env_state.info.get(key)


def make_update(env, cfg: PPOConfig, privileged_critic: bool = True, layout=None):
    """``update(train_state, carry, progress) -> (train_state, carry, stats)``, to be jitted.

    ``layout`` (a ``devices.BatchLayout``): the update runs over a device mesh, the rollout's
    transitions gathered once and every minibatch split over the devices (``devices.py``); None:
    one device.

    ``stats`` holds the losses, the learning rate, per-instance episode counts and successes of
    the episodes that ended in this rollout, episode return/length sums, and the rollout mean of
    every ``metrics`` entry of the env state (reward terms included).
    """
    policy = make_policy(cfg)
    num_instances = env.num_instances

    def value_of(train_state: TrainState, critic_obs: jax.Array) -> jax.Array:
        return policy.value(train_state.params, train_state.critic_stats, train_state.value_stats, critic_obs)

    def env_step(step_carry, _):
        carry, train_state, rng = step_carry
        rng, k_act = jax.random.split(rng)
        state = carry.env_state
        obs, critic_obs = state.obs, critic_input(state, privileged_critic)
        mean = policy.actor_mean(train_state.params, train_state.obs_stats, obs)
        log_std = train_state.params["log_std"]
        action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
        log_prob = gaussian_log_prob(mean, log_std, action)
        value = value_of(train_state, critic_obs)
        next_state = env.step(state, jnp.clip(action, -1.0, 1.0))
        final = final_critic_input(next_state, privileged_critic)
        bootstrap = value if final is None else value_of(train_state, final)
        done = next_state.done
        ep_return = carry.episode_return + next_state.reward
        ep_length = carry.episode_length + 1
        out = {
            "obs": obs, "critic_obs": critic_obs, "action": action, "log_prob": log_prob, "mean": mean,
            "value": value, "bootstrap": bootstrap, "reward": next_state.reward * cfg.reward_scale, "done": done,
            "truncated": next_state.info["truncated"], "instance": state.info["instance_id"],
            "success": next_state.metrics["success"], "ep_return": jnp.where(done, ep_return, 0.0),
            "ep_length": jnp.where(done, ep_length, 0), "metrics": next_state.metrics,
            "counted": done & carry.counted,
        }  # fmt: skip
        new_carry = RolloutCarry(
            next_state, jnp.where(done, 0.0, ep_return), jnp.where(done, 0, ep_length), carry.counted | done
        )
        return (new_carry, train_state, rng), out

    def update(train_state: TrainState, carry: RolloutCarry, progress: jax.Array):
        rng, k_roll = jax.random.split(train_state.rng)
        train_state = train_state._replace(rng=rng)
        (carry, _, _), traj = jax.lax.scan(
            env_step, (carry, train_state, k_roll), None, length=cfg.rollout_steps
        )
        last_value = value_of(train_state, critic_input(carry.env_state, privileged_critic))
        adv, target = gae(
            traj["reward"], traj["value"], traj["done"], traj["truncated"].astype(jnp.float32),
            last_value, cfg.gamma, cfg.gae_lambda, bootstrap=traj["bootstrap"],
        )  # fmt: skip
        flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
        adv_flat = flat(adv)
        batch = Batch(
            obs=flat(traj["obs"]), critic_obs=flat(traj["critic_obs"]), action=flat(traj["action"]),
            log_prob=flat(traj["log_prob"]), mean=flat(traj["mean"]), value=flat(traj["value"]),
            advantage=(adv_flat - adv_flat.mean()) / (adv_flat.std() + 1e-8), target=flat(target),
        )  # fmt: skip
        if layout is not None:
            batch = layout.gathered(batch)
        train_state, parts = sgd_epochs(train_state, batch, policy, cfg, progress, layout)
        if cfg.normalize_observations:
            train_state = train_state._replace(
                obs_stats=stats_update(train_state.obs_stats, batch.obs),
                critic_stats=stats_update(train_state.critic_stats, batch.critic_obs),
            )
        if cfg.normalize_values:
            train_state = train_state._replace(
                value_stats=stats_update(train_state.value_stats, batch.target[:, None])
            )
        done = traj["counted"].astype(jnp.float32)  # the episodes that ended and enter the statistics
        inst = traj["instance"].reshape(-1)
        stats = {
            **parts,
            "lr": train_state.lr,
            "action_std": jnp.exp(train_state.params["log_std"]).mean(),
            "value_mean": traj["value"].mean(),
            "instance_episodes": jax.ops.segment_sum(done.reshape(-1), inst, num_instances),
            "instance_successes": jax.ops.segment_sum(
                (done * traj["success"]).reshape(-1), inst, num_instances
            ),
            "episode_return_sum": (done * traj["ep_return"]).sum(),
            "episode_length_sum": (done * traj["ep_length"]).sum(),
            "metrics": jax.tree.map(jnp.mean, traj["metrics"]),
        }
        return train_state, carry, stats

    return update


def start_carry(env, rng: jax.Array, stage: int | jax.Array) -> RolloutCarry:
    state = env.reset(rng, stage)
    zeros = jnp.zeros(state.reward.shape, jnp.float32)
    return RolloutCarry(
        state, zeros, jnp.zeros(state.reward.shape, jnp.int32), jnp.zeros(state.reward.shape, bool)
    )


def set_stage(carry: RolloutCarry, stage: int) -> RolloutCarry:
    """Tell the env the curriculum stage (``info['stage']``: its next auto-resets draw from it, its
    reward switches and success criterion follow it at once). The episodes in flight began with
    the old stage's start, so, like each env's first episode, they leave the statistics: the new
    stage's curriculum window and success then hold only its own episodes (run 3's first window
    after its advance read 74.7 % on the old start's episodes, its stage's own rate was ~1 %)."""
    state = carry.env_state
    info = {**state.info, "stage": jnp.full_like(state.info["stage"], stage)}
    return carry._replace(env_state=state.replace(info=info), counted=jnp.zeros_like(carry.counted))
