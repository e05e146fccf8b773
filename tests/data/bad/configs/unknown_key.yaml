ppo:
  num_envz: 4096
