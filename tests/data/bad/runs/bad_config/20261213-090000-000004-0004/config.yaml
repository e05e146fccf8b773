ppo:
  num_envs: -3
