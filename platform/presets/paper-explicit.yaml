# The paper's explicit-grasp setup (SPEC.md): 16,384 envs, 2-stage curriculum, full reward.
env:
  representation: explicit
curriculum:
  # The nominal stage's pre-grasp also needs the object standing (max_tilt, rad; not the paper's):
  # the committed stage-1 policy reaches its pre-grasp in all its train attempts from the nominal
  # start, with the object standing in 62 % (docs/results.md "The upright rule").
  stages:
    - {name: nominal, placement: near, max_tilt: 0.3, disabled_terms: [r_man], advance_success: 0.5}
    - {name: full, placement: full, advance_success: 1.0}
ppo:
  num_envs: 16384
