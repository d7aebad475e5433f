# mprrl-kit parameters: the one source of every hyperparameter and size.
# Types and ranges are declared in mprrl/infra/config.py (SCHEMA; a domain's own keys in mprrl/domains/<name>/schema.py); a bad value stops a stage before work.
# Override on the command line:  python 01_collect_demos.py --profile smoke demos.per_task=5 seed=7

domain: peg                  # peg | maze: the family the stages run (a section below each; `make all` runs both)
seed: 0                      # master seed; every stage derives its seeds from it
torch_threads: 1             # threads per process; `make -j2` runs two processes on 2 cores

skills:                      # stage 02: skill VAE, skill priors, oracle, BC policy (SPEC section 4)
  horizon: 10                # H, actions per skill (SPEC, firm)
  latent_dim: 10             # nz, size of the skill latent z (SPEC, firm)
  decoder: open_loop         # open_loop: z -> H actions (SPiRL) | closed_loop: (s_t, z) -> a_t each step (SPiRL's ClSPiRLMdl; P2: NOTES_expert.md)
  beta: 5.0e-4               # KL weight of the VAE; as in SPiRL's code both terms are means (MSE per action entry, KL per latent dim)
  vae_hidden: [256, 256]     # encoder and decoder MLP hidden sizes (open: MLP on the flattened H x 8 sequence, not SPiRL's LSTM; faster on CPU, H fixed)
  prior_hidden: [256, 256]   # skill prior p_i(z|s) MLP hidden sizes (raw obs in, scaled by OBS_SCALE inside)
  prior_min_log_std: -2.0     # floor of each skill prior's log std (std >= 0.135). Open: with the shared floor of -5 the priors collapsed to std 0.0067 where demos are near-deterministic, the priors of different shapes disagree there by KL 10^2-10^3, and the weighted KL of MPR-RL could not approach delta = 5 (alpha pinned at max_alpha, KL ~2700 on hexagon). -2 sits just above the VAE posteriors' typical std (~0.1), so a prior is never sharper than the skill code it predicts
  bc_hidden: [256, 256]      # BC policy hidden sizes: MUST equal the flat SAC actor's (rl section) so bc_sac loads it unchanged
  vae_steps: 3000            # VAE gradient steps per skill model (open: held-out rec. MSE 0.0133 at 3000 vs 0.0127 at 6000 on default demos)
  prior_steps: 3000          # gradient steps, all priors of one model together (on the frozen VAE's encodings; held-out NLL flat from ~3000)
  bc_steps: 3000             # BC policy gradient steps (held-out NLL nearly flat from ~3000)
  batch_size: 256            # sequences (VAE, priors) or transitions (BC) per gradient step
  lr: 1.0e-3                 # Adam learning rate for the VAE, priors and BC policy
  held_out_fraction: 0.2     # fraction of each shape's demo episodes held out for the metrics (split by episode, per shape)
  bc_action_clip: 0.999      # BC fits atanh(a); demo actions at exactly +-1 (clipped noise) are pulled in to this first
  fit_min_channel_sum: 1.0   # fit: sign agreement where |demo channel sum| > this (peg yaw: 3x noise 0.32)
  model_restarts: 1          # each skill model (VAE + priors) trained this many times; >1 keeps the restart whose worst own prior succeeds most alone (docs/method.md)
  selection_episodes: 30     # model_restarts > 1: episodes per own prior that judge a restart, reset seeds disjoint from the gates' and evaluations' (+-0.09 at 0.5)

discriminator:               # stage 03: task discriminator D(s, a, s') over a case's prior shapes (SPEC section 5)
  hidden: [256, 256]         # MLP hidden sizes; input is s / OBS_SCALE, a, (s' - s) / std(s' - s)
  steps: 1000                # gradient steps per case, class-balanced batches (open: held-out CE is flat at its lowest over ~500-1250 steps on default demos, then rises as D memorises episodes)
  batch_size: 256            # transitions per gradient step (an equal share from each prior shape)
  lr: 1.0e-3                 # Adam learning rate
  held_out_fraction: 0.2     # fraction of each shape's demo episodes held out (same seed-derived split as stage 02 when equal)

rl:                          # stage 04: skill-space SAC (MPR-RL, SPiRL) and flat SAC (mprrl/learners/sac.py)
  seeds: 3                   # seeds per (case, method): runs seed0..seed{seeds-1}
  episodes: 400              # training episodes per run (budget, <= 40k env steps at T=100; unchanged from v1)
  methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, mprrl_hardmax_pp, mprrl_uniform_pp, mprrl_adaptive_dyn, spirl, spirl_oracle, sac, bc_sac,
            mprrl_oracle_w, mprrl_oracle_w_wps, mprrl_evidence_w_wps, mprrl_learned_w_wps, mprrl_bayes_w_wps, mprrl_evidence_w, mprrl_learned_w, mprrl_critic_w, aspire]
            # v4's maze grid (issue 31): v3's 11; the oracle weights, both starts; the _wps rows G7 admits; the rules' own rows; ASPiRe
  gamma: 0.99                # discount per decision: per skill (H actions) for skill-space methods, per action for flat SAC (open: SPiRL's high-level setting)
  tau: 0.005                 # Polyak rate of the target critics per update
  critic_lr: 3.0e-4          # Adam learning rate of the twin critic
  actor_lr: 3.0e-4           # Adam learning rate of pi(z|s) / the flat actor
  alpha_lr: 3.0e-4           # flat SAC's Adam learning rate of log alpha: standard SAC's and SB3's (v1: 3e-3, shared with the skill learner)
  skill_alpha_lr: 3.0e-3     # skill-space log-alpha learning rate. Measured: at SPiRL's 3e-4, log alpha moves <= ~1 over ~3,500 updates; v2 grid @fc204d3 ended with alpha still falling and divergence 2.2-2.5 < delta/2 (README)
  batch_size: 256            # transitions per update
  buffer_size: 100000        # replay capacity (transitions); holds every transition of a default run
  critic_hidden: [256, 256]  # hidden sizes of each of the two Q networks (input: obs / OBS_SCALE and z or a)
  actor_hidden: [256, 256]   # flat SAC actor hidden sizes; MUST equal skills.bc_hidden (bc_sac loads the BC policy into it)
  policy_init: prior         # prior | random: pi(z|s) (methods with start prior_copy) starts as a copy of a skill prior (SPiRL does; mprrl: the case's pooled prior, spirl: pooled, oracle: its own) or fresh weights of the same architecture
  residual_hidden: [256, 256]  # the weighted-prior start's residual MLP of s (_wps methods; its last layer starts at 0): the prototype's size, [64, 64] gave maze T 0.71 against 0.83 (SPEC 12)
  init_alpha: 1.0            # initial alpha of both learners (log alpha = 0, as SPiRL and SB3; 0.1 let the KL run away early)
  target_divergence: 5.0     # delta: alpha is tuned so that the regularised divergence approaches this (nats; SPiRL's value)
  max_alpha: null            # bound on alpha of every skill-space method; null = none, as SPiRL (v1: 10, a safeguard; README)
  multi_prior_max_alpha: 1.0  # bound on alpha of the methods with one prior per task (pi does not see the weights): no fixed point, v3 dev 1 -> 2962; 1 = SPiRL's start
  alpha_target: above_floor    # alpha tunes D - c towards delta: no policy gets the weighted KL below its floor c (maze: 8-12 nats > delta, alpha 1 -> 65 in 90 episodes); v1, v2: divergence
  bayes_decay: 0.9          # mprrl_bayes_w: lambda, the log-evidence kept per transition (SPEC 12's prototype): evidence halves in ~7 steps, under one skill (H = 10), so a wall left behind stops deciding
  bayes_floor: 0.05         # mprrl_bayes_w: epsilon, D's softmax mixed with this much uniform (SPEC 12): one confident wrong transition moves a log-odds by at most log((1 - eps + eps/m) / (eps/m)) = 4.1 nats at m = 3
  weight_net_hidden: [64, 64]  # mprrl_evidence_w, mprrl_learned_w: g's MLP of the state features (open, not in SPEC 12: a small net for a smooth map of the maze's 2-d position; fixed before any run, not tuned)
  weight_net_lr: 1.0e-3      # Adam learning rate of g (open: the kit's supervised rate, skills.lr and discriminator.lr)
  weight_net_steps: 2        # Adam steps of g per skill transition, also in the warm-up (SPEC 12's prototypes: 2)
  weight_net_batch_size: 256  # env-step transitions per step of g (open: rl.batch_size's value)
  evidence_llr_floor: 0.05   # epsilon of each transition's LLR, log((1 - eps) softmax D + eps/m) + log m: rl.bayes_floor's value (SPEC 12), so one confident wrong transition costs at most log(m/eps) = 4.1 nats at m = 3 and no step dominates a 50-step sum
  evidence_discount: 0.98    # gamma_e of evidence-to-go E <- LLR + gamma_e E(s'), per env step (SPEC 12's prototype): a horizon of 1/(1 - 0.98) = 50 steps, about one room crossing in the maze (H = 10 steps span a cell)
  local_evidence_window: 10  # mprrl_learned_w: transitions of LLR summed ahead of s (SPEC 12's prototype: the next 10, one skill)
  critic_w_temperature: 1.0  # mprrl_critic_w: tau in units of the batch's spread of V across priors (SPEC 12's prototype), not tuned
  aspire_hidden: [128, 128, 128]  # aspire: its weight actor's MLP; ASPiRe's without BatchNorm (its published run: [128]*7 with BatchNorm; docs/method.md)
  aspire_lr: 3.0e-4          # aspire: Adam rate of the weight actor (ASPiRe's weight_lr)
  aspire_temperature: 0.1    # aspire: w = softmax(f(s) / T) (ASPiRe's --temperature)
  aspire_samples: 20         # aspire: composite-prior samples per state in its loss (ASPiRe's n_samples)
  aspire_lambda: 1.0         # aspire: weight of mean_i (w_i - 1/m)^2 in its loss (ASPiRe's lamda)
  aspire_lambda_min: 1.0e-3  # aspire: lambda's annealed floor, as a fraction of lambda (ASPiRe's min_coef)
  aspire_anneal_updates: 10000  # aspire: updates over which lambda falls linearly to its floor (ASPiRe's maze max_updates)
  skill_time_limit_done: true  # skill-space methods store the episode's last transition as done at the time limit, as SPiRL's sampler does (v1: false, bootstrap); flat SAC always bootstraps there (SB3)
  policy_min_log_std: -10.0  # floor of pi(z|s)'s log std, SPiRL's clamp [-10, 2] (v1: -2, the prior's floor, copied with its weights)
  target_entropy: -8.0       # flat SAC target entropy (-|A|)
  warmup_episodes: 50        # episodes before the first update (50 x T = 5,000 env steps: SPiRL's warm-up, CleanRL's learning_starts); actions from the (prior- or BC-initialised) policy, uniform random for sac (v1: 5)
  skill_updates_per_step: 1  # updates per high-level (skill) transition, as SPiRL (v1: 5)
  flat_updates_per_step: 1   # updates per env step for flat SAC (standard UTD 1; flat SAC is learner-bound)
  eval_period: 20            # evaluate the deterministic policy after every this many training episodes (and after the last): 20 points per curve, costing about as many env steps as training (v1: 10)
  eval_episodes: 20          # evaluation episodes, on a fixed set of reset seeds shared by every run; the headline figures (v1: 5, +-0.13 standard error with 3 seeds)
  checkpoint_period: 10      # save checkpoint.pt (networks, optimiser, replay, RNG, rows) every this many episodes
  matmul_precision: fp32     # fp32 | bf16: the learner's matmul operands in bf16 (about 1.3x faster updates on AVX512-BF16/AMX CPUs, `make bench`), not the same numbers; fp32 until 3 seeds show bf16 changes nothing a reader would see (issue 9)

plots:
  smooth_episodes: 20        # trailing moving-average window (episodes) applied per seed before mean/std over seeds
  final_episodes: 20         # "final success rate" = mean success over each run's last N training episodes
  success_threshold: 0.8     # episodes to reach this smoothed mean success rate (issue 5: 80%)
  prior_rollout_episodes: 50  # episodes per prior of "what the priors do alone" (stage 05; the evaluation seeds and more): +-0.07 at a rate of 0.5
  dpi: 120                   # resolution of the saved PNGs (small files, committed under results/)
  video_every: 2             # rollout GIFs: a frame every this many env steps (12 frames/s at 24 actions/s, played in real time)
  video_width: 256           # rollout GIFs: pixels per method's panel, height 3/4 of it (4 panels a row: the maze's 11 methods 1024 x 576 px)
  improvement_references: [mprrl_adaptive, mprrl_oracle_w_wps, spirl]  # P(ref > each other): the paper's rule; the oracle weights (how close a rule comes); the pooled prior (does it beat it)
  bootstrap_reps: 2000       # stratified-bootstrap resamples per 95% CI (IQM, P(improvement)): a 2.5% bound's own Monte-Carlo error is then ~6% of the bootstrap std (0.4-1.7 s a CI)

# ==== the peg family (mprrl/domains/peg/): peg-in-hole on a Franka Panda, four shapes (the paper's) ====
peg:
  artifacts_dir: artifacts/peg   # where every stage writes (one folder per stage)
  results_dir: results/peg       # where stage 05 writes the figures and tables committed in the repo
  # Transfer cases: target shape -> prior shapes (demos of the target are used only by spirl_oracle).
  cases:
    hexagon: [circle, square, triangle]
    square: [circle, hexagon, triangle]
  # The family card's other targets (stage 03b): a case model and an oracle each in stage 02, no RL grid.
  card_cases:
    circle: [hexagon, square, triangle]
    triangle: [circle, hexagon, square]
  env:
    # ---- physics and control step (sim.py) ----
    physics_hz: 240              # physics steps per second (PyBullet time step 1/240 s; SPEC: the damping law is validated here)
    action_repeat: 10            # physics steps per action (one control step = 1/24 s)
    solver_iterations: 50        # PyBullet constraint-solver iterations per physics step (its default)
    episode_steps: 100           # T: actions per episode (open: the expert needs 24-95, mean 43-47 (field; spiral 24-94, mean 45-53), search and up to 26 actions of turning included; random actions never succeed)
    # ---- action scaling: the equilibrium pose moves at most this much per action (this is the setpoint rate limit) ----
    max_step_xyz: 0.004          # m per action at |a| = 1 (0.1 m/s; keeps joint speeds far below the Panda's limits)
    max_step_yaw: 0.04           # rad per action at |a| = 1 (~1 rad/s)
    # ---- impedance: stiffness from the action mapped affinely into these ranges; constants otherwise ----
    stiffness_trans: [300.0, 1500.0]  # N/m, k_x k_y k_z (open: inside the measured stable 300-2000 at zeta 0.7)
    stiffness_yaw: [5.0, 30.0]   # Nm/rad, k_thz (open: SPEC's example range; both ends are tested for stability)
    stiffness_rot_xy: 30.0       # Nm/rad, constant k_rx = k_ry that keeps the peg vertical
    stiffness_null: 10.0         # Nm/rad, joint-space spring to the rest posture in the null space
    damping_ratio: 0.7           # zeta of D_i = 2 zeta sqrt(K_i Lambda_ii) (SPEC: 1.0 excites a joint-6 limit cycle at 240 Hz)
    friction: 0.3                # Coulomb friction peg-hole (open: dry metal/plastic order)
    # ---- workspace box around the hole (clamps the equilibrium pose), relative to the hole's rim centre ----
    workspace_xy: 0.04           # m, |x|, |y| of the setpoint from the hole axis
    workspace_z: [-0.05, 0.10]   # m, setpoint height range (5 mm below the hole floor .. 10 cm above the rim)
    workspace_yaw: 2.3           # rad, |yaw| of the setpoint from the hole's frame (132 deg: the triangle's +-120 deg fits at a +-90 deg range plus noise; joint 7 ~ -yaw stays 0.6 rad inside its limit)
    # ---- peg and hole geometry (shapes.py) ----
    peg_size: 0.025              # m, circumscribed diameter of every peg (circle: its diameter)
    peg_length: 0.12             # m, peg length
    peg_protrusion: 0.065        # m, peg tip below the fingertips (SPEC: at ~40 mm the fingers touch the rim)
    clearance: 0.001             # m per side between peg flats and hole walls (measured in tests/test_sim.py)
    hole_depth: 0.045            # m
    hole_wall: 0.05              # m, wall thickness (the block's top face reaches this far past the hole)
    hole_floor: 0.02             # m, thickness of the floor box
    circle_sides: 32             # polygon sides of the round hole (the round peg is an exact cylinder)
    peg_mount_yaw: 0.7854        # rad, the peg's turn in the hand about its axis (45 deg: aligned at joint 7 = 0, the centre of its +-166 deg; the standard mount leaves 121 deg on one side, short of the triangle's 120 deg plus noise)
    hole_x: 0.5                  # m, hole rim centre in the robot base frame
    hole_y: 0.0                  # m
    hole_top_z: 0.1              # m, rim height
    # ---- task ----
    success_depth: 0.025         # m, insertion depth of success (episode terminates)
    init_height: 0.03            # m, initial peg-tip height above the rim
    init_xy_radius: 0.012        # m, initial xy offset uniform in a disc of this radius (open: expert fine, blind search ~10x T)
    init_yaw_range: 1.5707       # rad, initial yaw offset uniform in [-this, this] (+-90 deg, the pre-registered rule of issue 18: case square's best other / own prior 0.74 here, 1.17 at v2's +-60; results/peg, results/peg/yaw60)
    hole_estimate_error: 0.005   # m, v2 information parity: the robot's hole estimate = true rim centre + error uniform in a disc of this radius, drawn at reset; the observed tip offset and the reward are relative to it (the expert's 5 mm of v1; real robots: error > clearance)
    reward_dist_scale: 10.0      # reward per step = -scale * |tip - estimated goal| (m); goal = estimated hole axis at success_depth
    success_bonus: 10.0          # reward added on the success step
    observe_setpoint: false      # obs += setpoint minus tip (xyz, yaw); true: P2 no better (NOTES_expert.md)
  demos:
    per_task: 600                # successful demos kept per shape (P2: 100 -> 300 -> 600: oracles robust to their seed, README)
    max_attempts: 800            # attempts per shape before stage 01 gives up (fails loudly; the circle keeps ~95%)
    action_noise: 0.1            # std of Gaussian noise added to the expert's motion actions (then clipped to [-1, 1])
    stiffness_noise: 0.1         # std of Gaussian noise added to the expert's stiffness actions
    # ---- the scripted expert (expert.py) ----
    expert: field                # field: a stationary policy of obs and setpoint (peg v3) | spiral: v1/v2's phase machine
    estimate_error: 0.0          # m, a private hole-position error of the expert on top of the observation's (v2: none, the expert reads only the observation, whose estimate is env.hole_estimate_error; v1: 0.005)
    probe_episodes: 100          # episodes per shape of the shared probe policy (dynamics discriminator), same reset seeds for every shape, all kept
    approach_height: 0.004       # m, tip height above the rim while moving over the hole and aligning yaw
    xy_tolerance: 0.0015         # m, approach done when within this of the estimated hole centre
    yaw_tolerance: 0.03          # rad, spiral: and the yaw within this of the nearest symmetric angle (field: below)
    descend_force: 8.0           # N, how hard the expert presses down (setpoint below the tip by force / k_z)
    stuck_depth: 0.003           # m, still above this depth after stuck_steps of pressing -> search
    stuck_steps: 3               # actions
    spiral_pitch: 0.002          # m, radius growth per turn of the search spiral (below the ~3 mm capture range)
    spiral_step: 0.002           # m, arc length per action along the spiral
    stiff_trans: 1200.0          # N/m, stiffness while approaching (stiff)
    compliant_trans: 350.0       # N/m, lateral stiffness while searching and inserting (compliant)
    insert_trans_z: 800.0        # N/m, vertical stiffness while descending and inserting
    stiff_yaw: 25.0              # Nm/rad, yaw stiffness while aligning
    compliant_yaw: 8.0           # Nm/rad, yaw stiffness while searching and inserting
    rim_height: 0.002            # m, field: a tip below this above the rim (not in the hole) is on the rim: search
    search_radius: 0.013         # m, field: beyond this offset from the estimate the search heads back to it
    descend_yaw_tolerance: 0.3   # rad, field: descend, still turning, within this of the fit (demos meet the rim misaligned)
    rim_yaw_tolerance: 0.1       # rad, field: on the rim further off the fit -> lift, turn (search drifts <= 0.011; P2 fails: 0.26)
    # ---- the dynamics discriminator's probe (probe.py) ----
    probe: sweep                 # sweep: press and sweep the yaw so each hole's symmetry shows (peg v3) | spiral: v1/v2's
    probe_force: 8.0             # N, sweep: pressing force on the rim and in the hole (the expert's descend_force)
    probe_sweep_amplitude: 0.6   # rad, sweep: +-34 deg about the first yaw: every window holds a hexagon fit (60 deg)
    probe_sweep_rate: 0.04       # rad per action, sweep: the yaw setpoint's speed (max_step_yaw: the fastest allowed)
    probe_yaw_stiffness: 8.0     # Nm/rad, sweep: yaw compliant as the expert's search, so walls can stop the turn
  skills:                        # stage 02 on the peg where it differs from the shared skills section (peg v3, gate P2)
    decoder: closed_loop         # P2 with C's demos and steps: open loop 0.74/0.72/0.74/0.76, closed 0.84/0.80/0.80/0.86
    prior_steps: 30000           # the priors underfit the first turn at 3000 (hexagon wrong 33-42%); ~6 min per case model
    model_restarts: 3            # P2: one model seed of three fails (case square's triangle 0.54 / 0.88 / 0.88, p2_seeds.csv); the best of 3 by rollouts
    vae_steps: 6000              # the closed-loop VAE reads the states too: case hexagon's own priors 0.80/0.68/0.54 at 3000, 0.92/0.88/0.96
  rl:                            # stage 04 on the peg where it differs from the shared rl section (peg v3)
    skill_updates_per_step: 2    # HL compute: the most a session's grid allows (measured at 4: skill runs ~250 s, make all ~3 h 15 min; README)
    methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, spirl, spirl_oracle, sac, bc_sac,
              mprrl_oracle_w, mprrl_oracle_w_wps, mprrl_evidence_w, mprrl_learned_w, mprrl_critic_w, aspire,
              mprrl_evidence_w_wps, mprrl_learned_w_wps, mprrl_bayes_w_wps]
              # v4's peg grid: v3's 8 (SPEC's 7 + adaptive_pp); as the maze's; the _wps rows G7 admitted (results/peg/g7_v4)
  gates:                         # stage 03b: measured before any RL run (README "Gates")
    episodes: 50                 # fixed episodes per prior source: +-0.07 at a rate of 0.5
    expert_min: 0.9              # SPEC: the expert inserts in >= 90% of episodes on every shape
    own_prior_min: 0.8           # P2 (peg v3 issue): each shape's own prior alone inserts in >= 80%
    non_target_max: null         # no absolute bound on the peg: the rule is relative to the own prior
    non_target_max_ratio: 0.8    # a case tests transfer only if every non-target prior stays below 0.8 x the own
    discriminator_min: 0.7       # the peg v3 issue's aim for the dynamics discriminator in contact
    yaw_oracle_episodes: 240     # the oracle's table: ~20 episodes per 15-deg bin of +-90 (+-0.11 at 0.5); issue 28's measurement
    weight_agreement_min: 0.5    # G7 (yaw_oracle --weights): mean weight on the bin's best prior >= this on replay states in bins with one, case square: the maze's majority bar
                                 # v4: remade on the remade gates' models, as the maze's (seeds 0-2 of every non-privileged _wps row, case square)
  discriminator:
    contact_threshold: 1.0     # N; a transition counts as "in contact" for the accuracy split when |f_z| of s or s' exceeds this (open: above sensor noise, below any real touch)
  plots:
    waypoint_seed: 1           # reset seed of the target env giving the one state of the 10-waypoint figure (open: any fixed seed; this one starts the peg 8.5 mm off the hole axis and 0.21 rad off in yaw on the default env, near the mean offset of 8 mm of the 12 mm disc)

# ==== the maze family (mprrl/domains/maze/): a point mass in PointMaze, the positive control (SPEC section 10) ====
maze:
  artifacts_dir: artifacts/maze
  results_dir: results/maze
  # Case T: target T, priors A, B, C; case C: target C, priors A, B, T. In each, one prior has the target's
  # first wall column, another its second, the third neither: only priors composed by state solve it.
  cases:
    T: [A, B, C]
    C: [A, B, T]
  card_cases: {}                 # the maze's family card: its two cases (G2-G4 measure the rest)
  env:
    layouts: {A: [1, 0, 1, 0], B: [0, 1, 0, 1], C: [0, 1, 1, 0], T: [1, 0, 0, 1]}  # open gates (U1, L1, U2, L2): column 4's upper and lower, column 7's (SPEC)
    grid_shape: [7, 11]          # rows, columns of 1-m cells: outer walls, rooms at columns 1-3, 5-6, 8-9 (SPEC)
    wall_columns: [4, 7]         # the two inner wall columns, each with a gate in every gate row (SPEC)
    gate_rows: [2, 4]            # upper and lower gate (SPEC)
    goal_cell: [3, 9]            # the right room's middle cell (SPEC)
    fins: [[3, 3], [3, 6], [3, 8]]  # room cells walled in every maze, between a wall column's gates: a ball stopped at a shut gate cannot slide to the open one (without: pooled prior 1.00 on T)
    start_column: 1              # task starts: this column of the left room, rows 1-5 (SPEC)
    start_noise: 0.25            # m, uniform start noise in x and y around the cell's centre (PointMaze's own)
    action_repeat: 5             # PointMaze steps (0.01 s) per action: 0.05 s, so a skill of H = 10 spans about one cell (at 10, two: G2/G4 failed)
    episode_steps: 200           # T: about twice the expert's longest task episode (80-113 actions at action_repeat 5)
    probe_steps: 40              # the probe's episode length (actions): short probes stay at the gates they start beside (differing s' 4.6% -> 5.8%)
    velocity_scale: 1.0          # m/s, the observation's velocity scale: the expert's measured vx, vy std (0.93-1.31)
  demos:
    per_task: 100                # demos per maze, from every free cell (SPEC: ~100)
    max_attempts: 300            # stage 01 gives up on a maze after this many expert episodes
    probe_episodes: 500          # probe episodes per maze, same reset seeds in every maze: 20,000 transitions, as 100 x 200
    action_noise: 0.1            # std of the Gaussian noise on the expert's action (SPEC)
    pd_kp: 1.0                   # action per m of position error: saturates one cell from the target
    pd_kd: 0.4                   # action per m/s: about critical damping with kp = 1 (100 N on the 4.19 kg ball)
    probe_action_std: 0.3        # the probe's smoothed random force: 1.8 m/s mean speed (expert 2.2), touching a wall in ~55% of steps
    probe_corr_steps: 40         # its persistence in actions (2 s): one push carries the ball across a cell into walls and gates
  rl:                            # stage 04 on the maze where it differs from the shared rl section (fixed before any maze RL run)
    seeds: 5                     # 10 cost ~2.4 h on 2 cores at this budget; 5 is the fewest whose IQM trims a run each side
    episodes: 100                # budget: <= 20,000 env steps at T = 200; the grid's cost is ~75 min on 2 cores (README)
    warmup_episodes: 10          # 2,000 env steps before the first update (SPiRL's maze: 5,000 of its 3M steps; here a tenth of the budget)
    target_divergence: 1.0       # delta: SPiRL's maze value (td_schedule_params p = 1); the peg keeps its kitchen value 5
    eval_period: 10              # 10 points per curve, 20 episodes each (the shared eval_episodes)
  gates:                         # stage 03b, SPEC section 10's G1-G5
    episodes: 50                 # fixed episodes per prior source (SPEC's 50 left-room episodes)
    scripted_episodes: 20        # episodes of each scripted check (SPEC's 20)
    expert_min: 0.95             # G1: the expert in every maze
    own_prior_min: 0.8           # G2: each maze's own prior alone in its own maze
    non_target_max: 0.2          # G3: every single non-target prior and the pooled prior alone on the target
    non_target_max_ratio: null   # the absolute bound of G3 decides
    switch_min: 0.7              # G4: the region switch of the learned non-target priors
    discriminator_min: 0.8       # G5: D's held-out accuracy where s' differs between the prior mazes, up to mazes alike there
    weight_agreement_min: 0.5    # G7 admits a rule's _wps row to the v4 grid: mean sum_i w_i oracle_i >= this on replay and eval states, both cases: a majority on the right prior
                                 # v4: G7 remade before the grid, at its commit and settings, seeds 0-2 of every non-privileged _wps row (results/maze/README.md)

profiles:
  # CI smoke test: the whole chain in a few minutes on 2 cores. Numbers shrink, code paths do not.
  smoke:
    skills: {vae_steps: 60, prior_steps: 40, bc_steps: 40}  # gradient steps: every stage-02 code path in 20-30 s (sizes unchanged, so stage 04 loads the same shapes)
    discriminator: {steps: 60}  # gradient steps: stage 03 in 10-15 s
    plots: {prior_rollout_episodes: 2, bootstrap_reps: 200,  # bootstrap: 1 seed has no CI; 200 keeps any override of rl.seeds quick
            video_every: 10, video_width: 128}  # the GIFs' code paths: small frames, a few per panel (rendering time goes with pixels)
    gates: {episodes: 2}       # the gates' code paths, not their values
    rl: {methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, mprrl_hardmax_pp, mprrl_uniform_pp,
                   mprrl_adaptive_dyn, mprrl_adaptive_dyn_pp, mprrl_bayes_w, spirl, spirl_oracle, sac, bc_sac,
                   mprrl_uniform_wps, mprrl_adaptive_wps, mprrl_evidence_w, mprrl_learned_w, mprrl_evidence_w_wps,
                   mprrl_critic_w, aspire, mprrl_bayes_w_wps, mprrl_learned_w_wps, mprrl_critic_w_wps, aspire_wps,
                   mprrl_oracle_w, mprrl_oracle_w_wps],  # every method, the privileged ones too (both domains have oracle weights)
         seeds: 1, episodes: 3, warmup_episodes: 1, skill_updates_per_step: 2, batch_size: 32, eval_period: 2, eval_episodes: 1, checkpoint_period: 1, critic_hidden: [32, 32],
         residual_hidden: [32, 32]}  # every method in seconds
    maze:
      artifacts_dir: artifacts_smoke/maze
      results_dir: artifacts_smoke/maze/results
      demos: {per_task: 4, max_attempts: 20, probe_episodes: 15}  # 15 short probes: held-out transitions where s' differs (G5's side)
      gates: {scripted_episodes: 2}
    peg:
      artifacts_dir: artifacts_smoke/peg
      results_dir: artifacts_smoke/peg/results
      env: {episode_steps: 80}  # shorter episodes; the expert still finishes in time in 94-99% per shape (field; stage 01 keeps the successes)
      skills: {batch_size: 64,  # the closed-loop decoder steps through each sequence: a quarter of the batch, a third of stage 02's time
               model_restarts: 2, selection_episodes: 1}  # the restarts' code path: one other restart, judged on one episode
      demos: {per_task: 4, max_attempts: 20, probe_episodes: 3}
      gates: {yaw_oracle_episodes: 4}  # the oracle table's code paths (most bins empty: uniform there)
  # Experiment v3 (results/v3/<domain>/): the maze grid made at 0d39a68, the peg grid at c054fed, before the pinned
  # numerics, the weighted-prior start and the new weight rules. Their rows and folders; the rest are today's
  # defaults. `make all PROFILE=v3`.
  v3:
    rl: {methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, mprrl_hardmax_pp, mprrl_uniform_pp,
                   mprrl_adaptive_dyn, spirl, spirl_oracle, sac, bc_sac]}  # the maze's v3 grid of 11 methods
    skills: {model_restarts: 1}  # one training per skill model
    plots: {improvement_references: [mprrl_adaptive]}  # v3 read P(improvement) of the paper's rule alone
    maze: {artifacts_dir: artifacts_v3/maze, results_dir: results/v3/maze}
    peg:
      artifacts_dir: artifacts_v3/peg
      results_dir: results/v3/peg
      rl: {methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, spirl, spirl_oracle, sac, bc_sac]}  # SPEC's 7 + adaptive_pp
  # Experiment v1, as first built and run (results/v1/): the agent observed the exact hole, the expert
  # searched with a private 5 mm error, and the learner used v1's settings. `make all PROFILE=v1`.
  v1:
    domain: peg
    skills: {decoder: open_loop, prior_steps: 3000, vae_steps: 3000, model_restarts: 1}
    plots: {improvement_references: [mprrl_adaptive]}  # v1 and v2 read P(improvement) of the paper's rule alone
    rl: {methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, spirl, spirl_oracle, sac, bc_sac], alpha_lr: 3.0e-3,
         skill_alpha_lr: 3.0e-3, max_alpha: 10.0, multi_prior_max_alpha: null, skill_time_limit_done: false, policy_min_log_std: -2.0,
         warmup_episodes: 5, skill_updates_per_step: 5, eval_period: 10, eval_episodes: 5, alpha_target: divergence}
    peg:
      artifacts_dir: artifacts_v1
      results_dir: results/v1
      card_cases: {}            # v1 had no family card
      env: {hole_estimate_error: 0.0, observe_setpoint: false, peg_mount_yaw: 0.0, workspace_yaw: 1.75, init_yaw_range: 1.047}
      demos: {expert: spiral, estimate_error: 0.005, probe: spiral, per_task: 100, max_attempts: 300}
  # Experiment v2 (results/v2/): the peg grid of 66 runs made at 63ef83d. Peg v3 (in progress) changes the
  # defaults; this profile keeps v2 reproducible. `make all PROFILE=v2`.
  v2:
    domain: peg
    rl: {alpha_target: divergence, multi_prior_max_alpha: null, skill_updates_per_step: 1,  # v2's alpha (on the weighted KL, unbounded), compute
         methods: [mprrl_adaptive, mprrl_hardmax, mprrl_uniform, mprrl_adaptive_pp, mprrl_hardmax_pp, mprrl_uniform_pp,
                   mprrl_adaptive_dyn, spirl, spirl_oracle, sac, bc_sac]}  # v2's grid of 11 methods
    skills: {decoder: open_loop, prior_steps: 3000, vae_steps: 3000, model_restarts: 1}  # v2's decoder and steps, one training
    plots: {improvement_references: [mprrl_adaptive]}  # v2 read P(improvement) of the paper's rule alone
    peg:
      artifacts_dir: artifacts_v2
      results_dir: results/v2
      card_cases: {}            # v2 had no family card
      env: {observe_setpoint: false, peg_mount_yaw: 0.0, workspace_yaw: 1.75, init_yaw_range: 1.047}  # v2's 19-d obs, mount, reach, range
      demos: {expert: spiral, probe: spiral, per_task: 100, max_attempts: 300}  # v2's expert (the phase machine), probe, demos
