# The trainer's own point-mass reach task (platform/train/toy.py): checks PPO, curriculum, resume and
# eval end to end on a CPU in about a minute, without the robot env or a dataset.
env:
  kind: toy
  episode_steps: 50
  noise: {enabled: true}
reward:
  scales: {r_T: 50.0}
curriculum:
  window_episodes: 100
  stages:
    - {name: near, placement: near, advance_success: 0.5, min_episodes_per_instance: 20}
    - {name: full, placement: full, advance_success: 1.0}
ppo:
  num_envs: 64
  rollout_steps: 16
  num_minibatches: 4
  update_epochs: 4
  total_env_steps: 150000
  hidden_sizes: [64, 64]
  reward_scale: 0.1
eval:
  attempts: 20
  episode_steps: 100
  num_envs: 120
logging:
  log_every_updates: 5
  checkpoint_every_min: 1.0
