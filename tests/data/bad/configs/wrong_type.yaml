ppo:
  num_envs: lots
