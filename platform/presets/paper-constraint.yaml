# The paper's constraint-based setup (SPEC.md): index fingertip + hand rotation, 3-stage curriculum.
env:
  representation: constraint
curriculum:
  # The paper (Sec. "Curriculum" of the constraint representation) extends the explicit
  # curriculum, whose first stage disables r_man, by splitting that first stage in two: reach
  # (very close, no lift), then lift ("otherwise the same as step 1"); the full reward comes with
  # the full stage. With r_man on in the reach stage, r_orient (x500) outweighed r_ip ~100 to 1
  # and D_ip did not fall in 300 k CPU steps (docs/results.md, session 14).
  # The reach stage's success also needs the object standing (max_tilt, rad; not the paper's):
  # without it GPU run 4 learnt to knock drills and spray bottles over and meet the constraint on
  # the lying object (docs/results.md "The upright rule"), which no lift stage can build on.
  stages:
    - {name: reach, placement: near, lift_required: false, max_tilt: 0.3, disabled_terms: [r_man], advance_success: 0.5}
    - {name: lift, placement: far, lift_required: true, disabled_terms: [r_man], advance_success: 0.5}
    - {name: full, placement: full, lift_required: true, advance_success: 1.0}
ppo:
  num_envs: 16384
