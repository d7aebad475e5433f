domain: maze
seed: 0
torch_threads: 1
skills:
  horizon: 10
  latent_dim: 10
  decoder: open_loop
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
  vae_steps: 3000
  prior_steps: 3000
  bc_steps: 3000
  batch_size: 256
  lr: 0.001
  held_out_fraction: 0.2
  bc_action_clip: 0.999
  fit_min_channel_sum: 1.0
  model_restarts: 1
  selection_episodes: 30
discriminator:
  hidden:
  - 256
  - 256
  steps: 1000
  batch_size: 256
  lr: 0.001
  held_out_fraction: 0.2
rl:
  seeds: 5
  episodes: 100
  methods:
  - mprrl_adaptive
  - mprrl_hardmax
  - mprrl_uniform
  - mprrl_adaptive_pp
  - mprrl_hardmax_pp
  - mprrl_uniform_pp
  - mprrl_adaptive_dyn
  - spirl
  - spirl_oracle
  - sac
  - bc_sac
  - mprrl_oracle_w
  - mprrl_oracle_w_wps
  - mprrl_evidence_w_wps
  - mprrl_learned_w_wps
  - mprrl_bayes_w_wps
  - mprrl_evidence_w
  - mprrl_learned_w
  - mprrl_critic_w
  - aspire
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
  target_divergence: 1.0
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
  warmup_episodes: 10
  skill_updates_per_step: 1
  flat_updates_per_step: 1
  eval_period: 10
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
artifacts_dir: artifacts/maze
results_dir: results/maze
cases:
  T:
  - A
  - B
  - C
  C:
  - A
  - B
  - T
card_cases: {}
env:
  layouts:
    A:
    - 1
    - 0
    - 1
    - 0
    B:
    - 0
    - 1
    - 0
    - 1
    C:
    - 0
    - 1
    - 1
    - 0
    T:
    - 1
    - 0
    - 0
    - 1
  grid_shape:
  - 7
  - 11
  wall_columns:
  - 4
  - 7
  gate_rows:
  - 2
  - 4
  goal_cell:
  - 3
  - 9
  fins:
  - - 3
    - 3
  - - 3
    - 6
  - - 3
    - 8
  start_column: 1
  start_noise: 0.25
  action_repeat: 5
  episode_steps: 200
  probe_steps: 40
  velocity_scale: 1.0
demos:
  per_task: 100
  max_attempts: 300
  probe_episodes: 500
  action_noise: 0.1
  pd_kp: 1.0
  pd_kd: 0.4
  probe_action_std: 0.3
  probe_corr_steps: 40
gates:
  episodes: 50
  scripted_episodes: 20
  expert_min: 0.95
  own_prior_min: 0.8
  non_target_max: 0.2
  non_target_max_ratio: null
  switch_min: 0.7
  discriminator_min: 0.8
  weight_agreement_min: 0.5
profile: default
