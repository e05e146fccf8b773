ppo: [1, 2
