"""The maze domain's own keys of params.yaml (section `maze:`), declared with their types and ranges.

mprrl/infra/config.py validates them beside the shared keys when `domain: maze`; the values live in params.yaml.
The mazes are data: env.layouts names each one's open gates, and those names are the domain's tasks.
"""
from mprrl.infra.config import Bool, ConfigError, Float, Int, List, Str, _fail

ORACLE_WEIGHTS = True  # domain.py has oracle_weights (G4's room rule): the privileged methods may run here
LEAF_MAPPINGS = {"env.layouts"}  # the layouts are data: a mapping read whole, not descended into
GATE_TUPLE = List(Int(0, 1), 4, 4)  # (U1, L1, U2, L2): the upper and lower gate of each wall column, 1 = open


def Layouts():
    """{maze name: (U1, L1, U2, L2)}: at least two mazes, distinct names."""
    def check(key, v):
        if not isinstance(v, dict) or len(v) < 2:
            _fail(key, v, "expected a mapping of at least two maze names to gate tuples [U1, L1, U2, L2]")
        return {Str()(key, name): GATE_TUPLE(f"{key}.{name}", gates) for name, gates in v.items()}
    return check


def check(cfg):
    """The family's geometry across the env keys (layouts.py's checks, before any stage writes): wall columns and
    gate rows inside the outer walls, one gate entry per (wall column, gate row) in every layout, fins in room
    cells, the goal and every start cell free, the goal reachable from every free cell of every maze."""
    from mprrl.domains.maze import layouts  # numpy only
    try:
        layouts.family_grids(cfg["env"])
    except ValueError as e:
        raise ConfigError(f"env (the maze's geometry): {e}") from None


def tasks(cfg):
    """The maze names (env.layouts' keys), in params.yaml's order."""
    return list(cfg["env"]["layouts"])


SCHEMA = {
    # --- env: the family's geometry and the PointMaze task (layouts.py, env.py) ---
    "env.layouts": Layouts(),
    "env.grid_shape": List(Int(3, 101), 2, 2),
    "env.wall_columns": List(Int(1, 100), 1, 10, unique=True),
    "env.gate_rows": List(Int(1, 100), 1, 10, unique=True),
    "env.goal_cell": List(Int(0, 100), 2, 2),
    "env.fins": List(List(Int(0, 100), 2, 2), 0, 100),
    "env.start_column": Int(0, 100),
    "env.start_noise": Float(0.0, 0.5),
    "env.action_repeat": Int(1, 100),
    "env.episode_steps": Int(1, 100000),
    "env.probe_steps": Int(1, 100000),
    "env.velocity_scale": Float(1e-3, 100.0),
    # --- demos: the scripted expert and the probe (expert.py) ---
    "demos.action_noise": Float(0.0, 2.0),
    "demos.pd_kp": Float(0.0, 100.0),
    "demos.pd_kd": Float(0.0, 100.0),
    "demos.probe_action_std": Float(0.0, 2.0),
    "demos.probe_corr_steps": Int(1, 10000),
    # --- gates: the maze's own (domain.gates) ---
    "gates.switch_min": Float(0.0, 1.0),
    "gates.weight_agreement_min": Float(0.0, 1.0),
    "gates.scripted_episodes": Int(1, 100000),
}
