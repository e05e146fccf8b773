# Small enough for a 2-core CPU in minutes: 2 instances per category, few envs, short rollouts.
dataset:
  name: smoke
  instances_per_category: 3
  train_per_category: 2
  sdf:
    resolution: 32
env:
  # the GPU runs' contact caps: 2.2x the CPU's env steps/s (docs/performance.md "Contact caps on the CPU")
  max_geom_pairs: 12
  max_contact_points: 48
  episode_steps: 100  # more episodes (resets to the stage-1 start) per CPU minute
curriculum:
  window_episodes: 50  # per instance: few envs on a CPU, judge the stage on recent episodes
ppo:
  num_envs: 64
  # more, smaller updates per CPU minute (8 x 64 = 512 transitions, 8 epochs): the hand within
  # 3-5 cm of the target after 100 k steps, was 6-12 cm with 16 steps and 4 epochs (docs/results.md)
  rollout_steps: 8
  num_minibatches: 4
  update_epochs: 8
  total_env_steps: 200000
  hidden_sizes: [128, 64]
  # near-zero first actions (CleanRL's 0.01 last layer) and a per-dimension exploration noise: a
  # narrow one on the hand pose (std 0.14: 64 envs cannot average out a hand that wanders off) and
  # rl_games' std 1 on the 5 finger joints, which must travel ~0.9 rad to the grasp's. CPU runs O-R
  # in docs/results.md: 20 successes in 136 k steps (13 in the last 40 k), against 1 with one std
  # of 0.22 for all 11 dimensions
  actor_output_scale: 0.01
  init_log_std: [-2, -2, -2, -2, -2, -2, 0, 0, 0, 0, 0]
eval:
  attempts: 4
  num_envs: 32
  record_rollouts: 1
logging:
  log_every_updates: 5
  checkpoint_every_min: 1.0
