domain: peg
seed: 0
torch_threads: 1
skills:
  horizon: 10
  latent_dim: 10
  decoder: closed_loop
  beta: 0.0005
  vae_hidden:
  - 256
  - 256
  prior_hidden:
  - 256
  - 256
  prior_min_log_std: -2.0
  bc_hidden:
  - 256
  - 256
  vae_steps: 6000
  prior_steps: 30000
  bc_steps: 3000
  batch_size: 256
  lr: 0.001
  held_out_fraction: 0.2
  bc_action_clip: 0.999
  fit_min_channel_sum: 1.0
  model_restarts: 3
  selection_episodes: 30
discriminator:
  hidden:
  - 256
  - 256
  steps: 1000
  batch_size: 256
  lr: 0.001
  held_out_fraction: 0.2
  contact_threshold: 1.0
rl:
  seeds: 3
  episodes: 400
  methods:
  - mprrl_adaptive
  - mprrl_hardmax
  - mprrl_uniform
  - mprrl_adaptive_pp
  - spirl
  - spirl_oracle
  - sac
  - bc_sac
  - mprrl_oracle_w
  - mprrl_oracle_w_wps
  - mprrl_evidence_w
  - mprrl_learned_w
  - mprrl_critic_w
  - aspire
  - mprrl_evidence_w_wps
  - mprrl_learned_w_wps
  - mprrl_bayes_w_wps
  gamma: 0.99
  tau: 0.005
  critic_lr: 0.0003
  actor_lr: 0.0003
  alpha_lr: 0.0003
  skill_alpha_lr: 0.003
  batch_size: 256
  buffer_size: 100000
  critic_hidden:
  - 256
  - 256
  actor_hidden:
  - 256
  - 256
  policy_init: prior
  residual_hidden:
  - 256
  - 256
  init_alpha: 1.0
  target_divergence: 5.0
  max_alpha: null
  multi_prior_max_alpha: 1.0
  alpha_target: above_floor
  bayes_decay: 0.9
  bayes_floor: 0.05
  weight_net_hidden:
  - 64
  - 64
  weight_net_lr: 0.001
  weight_net_steps: 2
  weight_net_batch_size: 256
  evidence_llr_floor: 0.05
  evidence_discount: 0.98
  local_evidence_window: 10
  critic_w_temperature: 1.0
  aspire_hidden:
  - 128
  - 128
  - 128
  aspire_lr: 0.0003
  aspire_temperature: 0.1
  aspire_samples: 20
  aspire_lambda: 1.0
  aspire_lambda_min: 0.001
  aspire_anneal_updates: 10000
  skill_time_limit_done: true
  policy_min_log_std: -10.0
  target_entropy: -8.0
  warmup_episodes: 50
  skill_updates_per_step: 2
  flat_updates_per_step: 1
  eval_period: 20
  eval_episodes: 20
  checkpoint_period: 10
  matmul_precision: fp32
plots:
  smooth_episodes: 20
  final_episodes: 20
  success_threshold: 0.8
  prior_rollout_episodes: 50
  dpi: 120
  video_every: 2
  video_width: 256
  improvement_references:
  - mprrl_adaptive
  - mprrl_oracle_w_wps
  - spirl
  bootstrap_reps: 2000
  waypoint_seed: 1
artifacts_dir: artifacts/peg
results_dir: results/peg
cases:
  hexagon:
  - circle
  - square
  - triangle
  square:
  - circle
  - hexagon
  - triangle
card_cases:
  circle:
  - hexagon
  - square
  - triangle
  triangle:
  - circle
  - hexagon
  - square
env:
  physics_hz: 240
  action_repeat: 10
  solver_iterations: 50
  episode_steps: 100
  max_step_xyz: 0.004
  max_step_yaw: 0.04
  stiffness_trans:
  - 300.0
  - 1500.0
  stiffness_yaw:
  - 5.0
  - 30.0
  stiffness_rot_xy: 30.0
  stiffness_null: 10.0
  damping_ratio: 0.7
  friction: 0.3
  workspace_xy: 0.04
  workspace_z:
  - -0.05
  - 0.1
  workspace_yaw: 2.3
  peg_size: 0.025
  peg_length: 0.12
  peg_protrusion: 0.065
  clearance: 0.001
  hole_depth: 0.045
  hole_wall: 0.05
  hole_floor: 0.02
  circle_sides: 32
  peg_mount_yaw: 0.7854
  hole_x: 0.5
  hole_y: 0.0
  hole_top_z: 0.1
  success_depth: 0.025
  init_height: 0.03
  init_xy_radius: 0.012
  init_yaw_range: 1.5707
  hole_estimate_error: 0.005
  reward_dist_scale: 10.0
  success_bonus: 10.0
  observe_setpoint: false
demos:
  per_task: 600
  max_attempts: 800
  action_noise: 0.1
  stiffness_noise: 0.1
  expert: field
  estimate_error: 0.0
  probe_episodes: 100
  approach_height: 0.004
  xy_tolerance: 0.0015
  yaw_tolerance: 0.03
  descend_force: 8.0
  stuck_depth: 0.003
  stuck_steps: 3
  spiral_pitch: 0.002
  spiral_step: 0.002
  stiff_trans: 1200.0
  compliant_trans: 350.0
  insert_trans_z: 800.0
  stiff_yaw: 25.0
  compliant_yaw: 8.0
  rim_height: 0.002
  search_radius: 0.013
  descend_yaw_tolerance: 0.3
  rim_yaw_tolerance: 0.1
  probe: sweep
  probe_force: 8.0
  probe_sweep_amplitude: 0.6
  probe_sweep_rate: 0.04
  probe_yaw_stiffness: 8.0
gates:
  episodes: 50
  expert_min: 0.9
  own_prior_min: 0.8
  non_target_max: null
  non_target_max_ratio: 0.8
  discriminator_min: 0.7
  yaw_oracle_episodes: 240
  weight_agreement_min: 0.5
profile: default
