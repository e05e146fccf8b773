preset: paper-explicit
seed: 0
dataset:
  name: builtin
  root: null
  categories:
  - drill
  - spray_bottle
  - mug
  instances_per_category: 13
  train_per_category: 10
  seed: 0
  workers: 0
  mjx_seeds: 3
  coacd:
    threshold: 0.1
    max_convex_hull: 8
    preprocess_resolution: 50
    resolution: 1000
    mcts_iterations: 30
    mcts_nodes: 10
    mcts_max_depth: 2
    preprocess_mode: auto
    decimate: false
    max_ch_vertex: 256
    seed: 0
    timeout_s: 180.0
  collision:
    hulls_per_object: 4
    vertices_per_hull: 16
  sdf:
    resolution: 64
    padding: 0.03
robot:
  base_pos:
  - 0.1
  - 0.0
  - 0.0
  table_height: 0.0
  arm_kp: 4000.0
  arm_kv: 150.0
  hand_kp: 5.0
  hand_kv: 0.3
  ik_iterations: 3
  ik_damping: 0.02
  closed_form_ik: true
  palm_collision: box
  table_min:
  - 0.0
  - -0.6
  table_max:
  - 1.1
  - 0.6
  hand_length: 0.19
env:
  kind: mjx
  representation: explicit
  split: train
  control_dt: 0.03333333333333333
  substeps: 4
  episode_steps: 200
  solver_iterations: 5
  ls_iterations: 8
  max_geom_pairs: 12
  max_contact_points: 48
  fall_height: -0.05
  noise:
    enabled: true
    position_sigma: 0.003
    rotation_sigma_deg: 5.0
    clip_sigma: 3.0
  mass:
    mean:
      drill: 1.4
      spray_bottle: 0.5
      mug: 0.3
    std:
      drill: 0.2
      spray_bottle: 0.15
      mug: 0.07
    clip_sigma: 3.0
  init:
    p_upright: 0.2
    p_left: 0.4
    p_right: 0.4
    min_bbox_in_workspace: 0.75
    workspace_min:
    - 0.35
    - -0.35
    workspace_max:
    - 0.85
    - 0.35
    hand_height:
    - 0.25
    - 0.45
    near_offset: 0.05
  privileged_critic: true
reward:
  scales:
    r_hp: 1.0
    r_hr: 1.0
    r_hj: 1.0
    r_ip: 1.0
    r_reach: 1.0
    r_hold: 25.0
    r_orient: 500.0
    r_MP: 1.0
    r_lift: 1.0
    r_T: 5000.0
  disabled: []
  v_hand_linear: 1.0
  v_hand_angular: 3.141592653589793
  v_finger: 3.141592653589793
  v_fingertip_rel: 1.0
  hr_prox: 1.0
  hold_rho: 0.01
  threshold_position: 0.01
  threshold_rotation: 0.15
  threshold_joints: 0.1
  lift_offset: 0.15
  orient_reference: hand
curriculum:
  enabled: true
  stages:
  - name: nominal
    placement: near
    lift_required: false
    max_tilt: 0.3
    end_when_tipped: false
    disabled_terms:
    - r_man
    advance_success: 0.5
    advance_instances: 0.8
    min_episodes_per_instance: 20
  - name: upright
    placement: upright
    lift_required: false
    max_tilt: 0.3
    end_when_tipped: false
    disabled_terms: []
    advance_success: 0.5
    advance_instances: 0.8
    min_episodes_per_instance: 20
  - name: full
    placement: full
    lift_required: false
    max_tilt: null
    end_when_tipped: false
    disabled_terms: []
    advance_success: 1.0
    advance_instances: 1.0
    min_episodes_per_instance: 20
  window_episodes: 200
ppo:
  num_envs: 4096
  rollout_steps: 16
  total_env_steps: 2000000000
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 0.0003
  lr_schedule: adaptive
  kl_target: 0.016
  gamma: 0.95
  gae_lambda: 0.95
  clip_eps: 0.15
  value_coef: 4.0
  value_clip: true
  entropy_coef: 0.0
  bounds_loss_coef: 0.0001
  max_grad_norm: 1.0
  moment_warmup_updates: 2
  reward_scale: 0.01
  hidden_sizes:
  - 512
  - 256
  - 128
  critic_hidden_sizes: null
  activation: elu
  init_log_std: 0.0
  actor_output_scale: 1.0
  normalize_observations: true
  clip_observations: 5.0
  normalize_values: true
eval:
  attempts: 100
  episode_steps: 300
  split: all
  close_steps: 30
  lift_steps: 45
  lift_height: 0.15
  lift_fraction: 0.5
  index_tolerance: 0.02
  record_rollouts: 3
  num_envs: 1024
logging:
  runs_root: runs
  log_every_updates: 10
  checkpoint_every_min: 2.0
  keep_checkpoints: 1
  tensorboard: true
