ppo:
  num_envs: -16
