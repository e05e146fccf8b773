# The paper's constraint-based setup (SPEC.md): index fingertip + hand rotation, 3-stage curriculum.
env:
  representation: constraint
curriculum:
  stages:
    - {name: reach, placement: near, lift_required: false, advance_success: 0.5}
    - {name: lift, placement: far, lift_required: true, advance_success: 0.5}
    - {name: full, placement: full, lift_required: true, advance_success: 1.0}
ppo:
  num_envs: 16384
