# The paper's explicit-grasp setup (SPEC.md): 16,384 envs, 2-stage curriculum, full reward.
env:
  representation: explicit
curriculum:
  stages:
    - {name: nominal, placement: near, disabled_terms: [r_man], advance_success: 0.5}
    - {name: full, placement: full, advance_success: 1.0}
ppo:
  num_envs: 16384
