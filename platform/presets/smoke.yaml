# Small enough for a 2-core CPU in minutes: 2 instances per category, few envs, short rollouts.
dataset:
  name: smoke
  instances_per_category: 3
  train_per_category: 2
  sdf:
    resolution: 32
curriculum:
  window_episodes: 50  # per instance: few envs on a CPU, judge the stage on recent episodes
ppo:
  num_envs: 64
  rollout_steps: 16
  num_minibatches: 4
  update_epochs: 4
  total_env_steps: 200000
  hidden_sizes: [128, 64]
  # near-zero first actions and a narrower start: 64 envs cannot average out a policy that walks
  # the hand away (same 14 min on this CPU: mean hand distance 7-10 cm vs. 16-18 cm with 1.0 / -1.0;
  # docs/results.md "CPU runs of the real env")
  actor_output_scale: 0.01
  init_log_std: -1.5
eval:
  attempts: 4
  num_envs: 32
  record_rollouts: 1
logging:
  log_every_updates: 5
  checkpoint_every_min: 1.0
