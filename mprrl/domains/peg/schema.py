"""The peg domain's own keys of params.yaml (section `peg:`), declared with their types and ranges.

mprrl/infra/config.py validates them beside the shared keys when `domain: peg`; the values live in params.yaml.
"""
from mprrl.domains.peg.shapes import SHAPES as TASKS  # noqa: F401 (the domain's tasks)
from mprrl.infra.config import Bool, Choice, ConfigError, Float, Int, Range

ORACLE_WEIGHTS = True  # domain.py has oracle_weights (the best prior per raw-yaw bin, oracle.py)

# --- env: simulation, controller, shapes, task (sim.py, shapes.py, env.py) ---
ENV_SCHEMA = {
    "physics_hz": Int(60, 2000),
    "action_repeat": Int(1, 100),
    "solver_iterations": Int(1, 1000),
    "episode_steps": Int(1, 10000),
    "max_step_xyz": Float(1e-5, 0.05),
    "max_step_yaw": Float(1e-5, 0.5),
    "stiffness_trans": Range(10.0, 5000.0),
    "stiffness_yaw": Range(0.5, 200.0),
    "stiffness_rot_xy": Float(0.5, 500.0),
    "stiffness_null": Float(0.0, 500.0),
    "damping_ratio": Float(0.05, 2.0),
    "friction": Float(0.0, 2.0),
    "workspace_xy": Float(0.001, 0.2),
    "workspace_z": Range(-0.2, 0.5),
    "workspace_yaw": Float(0.0, 2.6),
    "peg_size": Float(0.005, 0.08),
    "peg_length": Float(0.03, 0.3),
    "peg_protrusion": Float(0.0, 0.2),
    "clearance": Float(0.0001, 0.01),
    "hole_depth": Float(0.005, 0.15),
    "hole_wall": Float(0.005, 0.2),
    "hole_floor": Float(0.002, 0.1),
    "circle_sides": Int(8, 128),
    "peg_mount_yaw": Float(-3.1416, 3.1416),
    "hole_x": Float(0.2, 0.8),
    "hole_y": Float(-0.5, 0.5),
    "hole_top_z": Float(0.0, 0.6),
    "success_depth": Float(0.001, 0.15),
    "init_height": Float(0.0, 0.2),
    "init_xy_radius": Float(0.0, 0.1),
    "init_yaw_range": Float(0.0, 1.5708),
    "hole_estimate_error": Float(0.0, 0.05),
    "reward_dist_scale": Float(0.0, 1000.0),
    "success_bonus": Float(0.0, 1000.0),
    "observe_setpoint": Bool(),
}
# --- demos: the scripted expert (expert.py) and stage 01 ---
DEMOS_SCHEMA = {
    "expert": Choice("field", "spiral"),
    "action_noise": Float(0.0, 2.0),
    "stiffness_noise": Float(0.0, 2.0),
    "estimate_error": Float(0.0, 0.05),
    "approach_height": Float(0.0, 0.1),
    "xy_tolerance": Float(1e-5, 0.05),
    "yaw_tolerance": Float(1e-4, 1.0),
    "descend_force": Float(0.0, 100.0),
    "stuck_depth": Float(0.0, 0.05),
    "stuck_steps": Int(1, 1000),
    "spiral_pitch": Float(1e-5, 0.01),
    "spiral_step": Float(1e-5, 0.02),
    "stiff_trans": Float(10.0, 5000.0),
    "compliant_trans": Float(10.0, 5000.0),
    "insert_trans_z": Float(10.0, 5000.0),
    "stiff_yaw": Float(0.5, 200.0),
    "compliant_yaw": Float(0.5, 200.0),
    "rim_height": Float(0.0, 0.1),
    "search_radius": Float(1e-4, 0.05),
    "descend_yaw_tolerance": Float(1e-4, 1.0),
    "rim_yaw_tolerance": Float(1e-4, 1.0),
    # ---- the dynamics discriminator's probe (probe.py) ----
    "probe": Choice("sweep", "spiral"),
    "probe_force": Float(0.0, 100.0),
    "probe_sweep_amplitude": Float(0.0, 1.75),
    "probe_sweep_rate": Float(1e-4, 0.5),
    "probe_yaw_stiffness": Float(0.5, 200.0),
}
SCHEMA = {**{f"env.{k}": v for k, v in ENV_SCHEMA.items()}, **{f"demos.{k}": v for k, v in DEMOS_SCHEMA.items()},
          "discriminator.contact_threshold": Float(0.0, 1000.0),  # the split of D's accuracy table
          "gates.yaw_oracle_episodes": Int(1, 100000),            # the yaw oracle's table (oracle.py)
          "gates.weight_agreement_min": Float(0.0, 1.0),          # G7's bar (yaw_oracle.py --weights)
          "plots.waypoint_seed": Int(0, 2**31 - 1)}               # the state of the 10-waypoint figure


def check(cfg):
    """The constraints across the peg's keys, before any stage writes."""
    env = cfg["env"]
    if env["success_depth"] > env["hole_depth"]:
        raise ConfigError(f"env.success_depth ({env['success_depth']}) is deeper than env.hole_depth "
                          f"({env['hole_depth']}): no episode could succeed")
