env:
  episode_steps: 0
