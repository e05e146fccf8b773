ppo:
  learning_rate: 1000
