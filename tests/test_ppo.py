"""PPO building blocks against float64 references, and the jitted update lowering the loss."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import PPOConfig
from fcg.train import ppo


def test_running_stats_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (5, 17, 1, 40)]
    stats = ppo.stats_init(4)
    for b in batches:
        stats = ppo.stats_update(stats, jnp.asarray(b, jnp.float32))
    everything = np.concatenate(batches)
    assert float(stats.count) == len(everything)
    np.testing.assert_allclose(stats.mean, everything.mean(0), rtol=1e-5)
    np.testing.assert_allclose(ppo.stats_std(stats), everything.std(0), rtol=1e-4)


def test_normalize_is_identity_before_data_and_clips():
    stats = ppo.stats_init(2)
    x = jnp.array([[3.0, -7.0]])
    np.testing.assert_allclose(ppo.normalize(stats, x, 5.0), [[3.0, -5.0]])
    stats = ppo.stats_update(stats, jnp.array([[0.0, 0.0], [2.0, 4.0]]))  # mean (1, 2), std (1, 2)
    np.testing.assert_allclose(ppo.normalize(stats, jnp.array([[2.0, 0.0]]), 5.0), [[1.0, -1.0]], rtol=1e-5)


def _gae_reference(rewards, values, dones, truncated, last_value, gamma, lam, bootstrap=None):
    bootstrap = values if bootstrap is None else bootstrap
    T = len(rewards)
    adv = np.zeros_like(values)
    next_adv, next_value = np.zeros_like(last_value), last_value
    for t in reversed(range(T)):
        r = rewards[t] + gamma * bootstrap[t] * truncated[t]
        nd = 1.0 - dones[t]
        delta = r + gamma * next_value * nd - values[t]
        next_adv = delta + gamma * lam * nd * next_adv
        adv[t] = next_adv
        next_value = values[t]
    return adv, adv + values


def test_gae_matches_loop_reference_with_truncation():
    rng = np.random.default_rng(1)
    T, N = 7, 3
    rewards, values = rng.normal(size=(T, N)), rng.normal(size=(T, N))
    dones = np.zeros((T, N))
    truncated = np.zeros((T, N))
    dones[2, 0] = 1  # terminal
    dones[4, 1] = truncated[4, 1] = 1  # time-out: bootstrapped
    last = rng.normal(size=N)
    adv, target = ppo.gae(
        *(jnp.asarray(x, jnp.float32) for x in (rewards, values, dones, truncated, last)), 0.95, 0.9
    )
    ref_adv, ref_target = _gae_reference(rewards, values, dones, truncated, last, 0.95, 0.9)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(target, ref_target, rtol=1e-5, atol=1e-5)
    # hand check of one entry: the terminal step t=2 of env 0 has advantage r - V
    assert float(adv[2, 0]) == pytest.approx(rewards[2, 0] - values[2, 0], abs=1e-5)
    # the truncated step t=4 of env 1 gets gamma * V(s_4) added and does not look past the reset
    assert float(adv[4, 1]) == pytest.approx(rewards[4, 1] + 0.95 * values[4, 1] - values[4, 1], abs=1e-5)
    # with the value of the episode's final observation (the env's final_obs) it bootstraps from that
    final = rng.normal(size=(T, N))
    adv, _ = ppo.gae(
        *(jnp.asarray(x, jnp.float32) for x in (rewards, values, dones, truncated, last)), 0.95, 0.9,
        bootstrap=jnp.asarray(final, jnp.float32),
    )  # fmt: skip
    ref_adv, _ = _gae_reference(rewards, values, dones, truncated, last, 0.95, 0.9, bootstrap=final)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    assert float(adv[4, 1]) == pytest.approx(rewards[4, 1] + 0.95 * final[4, 1] - values[4, 1], abs=1e-5)


def test_gaussian_kl_and_log_prob_hand_values():
    # KL(N(0,1) || N(1,1)) = 0.5; KL(N(0,1) || N(0,2^2)) = log 2 + 1/8 - 1/2
    kl = ppo.gaussian_kl(jnp.zeros((1, 1)), jnp.zeros(1), jnp.ones((1, 1)), jnp.zeros(1))
    assert float(kl[0]) == pytest.approx(0.5, abs=1e-6)
    kl = ppo.gaussian_kl(jnp.zeros((1, 1)), jnp.zeros(1), jnp.zeros((1, 1)), jnp.log(jnp.array([2.0])))
    assert float(kl[0]) == pytest.approx(np.log(2) + 1 / 8 - 0.5, abs=1e-6)
    lp = ppo.gaussian_log_prob(jnp.zeros((1, 2)), jnp.zeros(2), jnp.array([[1.0, 0.0]]))
    assert float(lp[0]) == pytest.approx(-0.5 - np.log(2 * np.pi), abs=1e-6)


def test_adaptive_lr_follows_rl_games_rule():
    lr = jnp.float32(1e-3)
    assert float(ppo.adapt_lr(lr, jnp.float32(0.05), 0.016)) == pytest.approx(1e-3 / 1.5)
    assert float(ppo.adapt_lr(lr, jnp.float32(0.001), 0.016)) == pytest.approx(1.5e-3)
    assert float(ppo.adapt_lr(lr, jnp.float32(0.016), 0.016)) == pytest.approx(1e-3)
    assert float(ppo.adapt_lr(jnp.float32(9e-3), jnp.float32(0.0), 0.016)) == pytest.approx(1e-2)  # capped


def _fixed_batch(cfg, n=256, obs_size=6, action_size=3, seed=0):
    rng = np.random.default_rng(seed)
    f = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    return ppo.Batch(
        obs=f(n, obs_size), critic_obs=f(n, obs_size + 1), action=f(n, action_size),
        log_prob=jnp.full((n,), -3.0), mean=jnp.zeros((n, action_size)), value=jnp.zeros(n),
        advantage=f(n), target=f(n),
    )  # fmt: skip


def test_jitted_update_lowers_the_ppo_loss_on_a_fixed_batch():
    cfg = PPOConfig(num_envs=64, rollout_steps=4, num_minibatches=4, update_epochs=4, hidden_sizes=[32, 32],
                    lr_schedule="constant", learning_rate=1e-3)  # fmt: skip
    state = ppo.init_train_state(jax.random.PRNGKey(0), 6, 7, 3, cfg)
    batch = _fixed_batch(cfg)
    policy = ppo.make_policy(cfg)
    # the behaviour policy: log-probs and means of the initial parameters
    mean = policy.actor_mean(state.params, state.obs_stats, batch.obs)
    batch = batch._replace(
        mean=mean, log_prob=ppo.gaussian_log_prob(mean, state.params["log_std"], batch.action),
        value=policy.value(state.params, state.critic_stats, state.value_stats, batch.critic_obs),
    )  # fmt: skip
    old_log_std = state.params["log_std"]

    def loss(params):
        return ppo.ppo_loss(params, batch, old_log_std, state, policy, cfg)

    before, parts_before = loss(state.params)
    new_state, parts = jax.jit(lambda s, b: ppo.sgd_epochs(s, b, policy, cfg, jnp.float32(0)))(state, batch)
    after, parts_after = loss(new_state.params)
    assert float(after) < float(before) - 0.05, (before, after)
    # both parts improve: the surrogate (it starts at -mean(adv) with ratio 1) and the value loss
    assert float(parts_after["loss/policy"]) < float(parts_before["loss/policy"]) - 0.02
    assert float(parts_after["loss/value"]) < float(parts_before["loss/value"])
    assert float(parts_before["loss/kl"]) == pytest.approx(0.0, abs=1e-6)
    assert float(parts["loss/kl"]) > 0
    # the optimiser state moved and Adam's count is epochs x minibatches
    assert int(jax.tree.leaves(new_state.opt_state)[0]) == cfg.update_epochs * cfg.num_minibatches


def test_value_loss_works_in_standardised_units():
    """With normalize_values the critic regresses (R - mean) / std of the return statistics, and the
    value clip acts in those units (rl_games' normalize_value)."""
    cfg = PPOConfig(num_envs=8, rollout_steps=4, num_minibatches=2, hidden_sizes=[8], value_clip=False)
    state = ppo.init_train_state(jax.random.PRNGKey(0), 6, 7, 3, cfg)
    returns = jnp.array([[0.0], [20.0]])  # mean 10, std 10
    state = state._replace(value_stats=ppo.stats_update(state.value_stats, returns))
    batch = _fixed_batch(cfg, n=16)
    batch = batch._replace(target=30.0 + batch.target)
    policy = ppo.make_policy(cfg)
    _, parts = ppo.ppo_loss(state.params, batch, state.params["log_std"], state, policy, cfg)
    out = policy.value_output(state.params, state.critic_stats, batch.critic_obs)
    std = float(np.sqrt(100.0 + 1e-5))
    expected = np.mean((np.asarray(out) - (np.asarray(batch.target) - 10.0) / std) ** 2)
    assert float(parts["loss/value"]) == pytest.approx(expected, rel=1e-5)
    # and the value in return units undoes the standardisation
    value = policy.value(state.params, state.critic_stats, state.value_stats, batch.critic_obs)
    np.testing.assert_allclose(value, np.asarray(out) * std + 10.0, rtol=1e-5)


def test_actor_output_scale_starts_near_zero_actions():
    """actor_output_scale 0.01 shrinks the initial action means 100x (last layer scaled, bias 0); the
    hidden layers and the critic are the default init, drawn from the same keys."""
    obs = jax.random.normal(jax.random.PRNGKey(1), (256, 6)) * 3.0
    states, means = {}, {}
    for scale in (1.0, 0.01):
        cfg = PPOConfig(
            num_envs=8, rollout_steps=4, num_minibatches=2, hidden_sizes=[16], actor_output_scale=scale
        )
        states[scale] = ppo.init_train_state(jax.random.PRNGKey(0), 6, 7, 3, cfg)
        means[scale] = ppo.make_policy(cfg).actor_mean(states[scale].params, states[scale].obs_stats, obs)
    assert float(jnp.abs(means[1.0]).mean()) > 0.05
    bias = states[1.0].params["actor"][-1]["b"]
    assert jnp.allclose(means[0.01], 0.01 * (means[1.0] - bias), atol=1e-6)
    assert jnp.array_equal(states[0.01].params["critic"][-1]["b"], states[1.0].params["critic"][-1]["b"])


def test_init_log_std_per_action_dimension():
    """One value broadcasts; a list sets each action dimension; a list of the wrong length or a
    value above 2 is an error naming the key."""
    from pydantic import ValidationError

    from fcg.errors import ConfigError

    base = dict(num_envs=8, rollout_steps=4, num_minibatches=2, hidden_sizes=[16])
    one = ppo.init_train_state(jax.random.PRNGKey(0), 6, 7, 3, PPOConfig(**base, init_log_std=-1.5))
    np.testing.assert_array_equal(one.params["log_std"], [-1.5, -1.5, -1.5])
    per = ppo.init_train_state(
        jax.random.PRNGKey(0), 6, 7, 3, PPOConfig(**base, init_log_std=[-2.0, -1.0, 0.0])
    )
    np.testing.assert_array_equal(per.params["log_std"], [-2.0, -1.0, 0.0])
    with pytest.raises(ConfigError, match="init_log_std has 2 values; the env's actions have 3"):
        ppo.init_train_state(jax.random.PRNGKey(0), 6, 7, 3, PPOConfig(**base, init_log_std=[0.0, 0.0]))
    with pytest.raises(ValidationError, match="must be <= 2"):
        PPOConfig(**base, init_log_std=[0.0, 2.5, 0.0])


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class _CountingState:
    obs: jax.Array
    privileged_obs: jax.Array
    reward: jax.Array
    done: jax.Array
    info: dict
    metrics: dict

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


class _FixedLengthEnv:
    """Env i plays instance i; its episodes last ``LENGTHS[i]`` steps and succeed iff ``SUCCEEDS[i]``."""

    LENGTHS, SUCCEEDS = jnp.array([2, 5]), jnp.array([True, False])
    num_instances, obs_size, privileged_obs_size, action_size = 2, 1, 1, 1

    def _state(self, t, done):
        zeros = jnp.zeros((2, 1))
        info = {
            "t": t,
            "instance_id": jnp.arange(2),
            "truncated": jnp.zeros(2, bool),
            "stage": jnp.zeros(2, jnp.int32),
        }
        return _CountingState(zeros, zeros, jnp.zeros(2), done, info,
                              {"success": (done & self.SUCCEEDS).astype(jnp.float32)})  # fmt: skip

    def reset(self, rng, stage):
        return self._state(jnp.zeros(2, jnp.int32), jnp.zeros(2, bool))

    def step(self, state, action):
        t = state.info["t"] + 1
        done = t >= self.LENGTHS
        return self._state(jnp.where(done, 0, t), done)


def _fixed_length_learner():
    """(jitted update, train state, carry) of PPO on :class:`_FixedLengthEnv`, 10-step rollouts."""
    cfg = PPOConfig(num_envs=2, rollout_steps=10, num_minibatches=1, update_epochs=1, hidden_sizes=[4])
    env = _FixedLengthEnv()
    update = jax.jit(ppo.make_update(env, cfg, privileged_critic=False))
    state = ppo.init_train_state(jax.random.PRNGKey(0), 1, 1, 1, cfg)
    return update, state, ppo.start_carry(env, jax.random.PRNGKey(1), 0)


def test_episode_statistics_leave_out_each_envs_first_episode():
    """All envs start their first episode at once (a fresh or resumed run), so the first rollouts
    would see only the short (here: the successful) ones end: those first episodes are not counted."""
    update, state, carry = _fixed_length_learner()
    state, carry, stats = update(state, carry, jnp.float32(0))
    # ended in steps 1-10: env 0 at 2, 4, 6, 8, 10 (the first not counted), env 1 at 5 and 10
    assert stats["instance_episodes"].tolist() == [4, 1] and stats["instance_successes"].tolist() == [4, 0]
    assert float(stats["episode_length_sum"]) == 4 * 2 + 5
    state, carry, stats = update(state, carry, jnp.float32(0))
    assert stats["instance_episodes"].tolist() == [5, 2] and stats["instance_successes"].tolist() == [5, 0]


def test_episodes_in_flight_at_a_stage_advance_are_not_counted():
    """An advance keeps the envs' episodes running; those began with the old stage's start, so the
    new stage's statistics (the curriculum's window) leave them out, as they do a first episode."""
    update, state, carry = _fixed_length_learner()
    state, carry, _ = update(state, carry, jnp.float32(0))
    carry = ppo.set_stage(carry, 1)
    assert carry.env_state.info["stage"].tolist() == [1, 1]
    state, carry, stats = update(state, carry, jnp.float32(0))
    # steps 11-20: env 0 ends at 12 (in flight at the advance: not counted), 14, 16, 18, 20;
    # env 1 at 15 (not counted) and 20. Without the rule: [5, 2] as in the test above.
    assert stats["instance_episodes"].tolist() == [4, 1] and stats["instance_successes"].tolist() == [4, 0]
