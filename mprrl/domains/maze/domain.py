"""The maze domain: a point mass in Gymnasium-Robotics' PointMaze, four mazes that differ in which gates
of two wall columns are open (docs/method.md, "The family and the cases"): the positive control of the kit.

What the stages ask of a domain (mprrl/domains/__init__.py lists it). The layouts and BFS live in layouts.py,
the env in env.py, the scripted expert, the probe and the experts' compositions in expert.py, the
scripted checks of the family in check_family.py, the figures of stage 05 in figures.py.
"""
from pathlib import Path

import numpy as np

from mprrl.domains.maze import check_family, layouts
from mprrl.domains.maze.env import ACT_DIM, OBS_DIM, MazeEnv, obs_scale  # noqa: F401 (the interface)
from mprrl.domains.maze.expert import MazeExpert, cell_of
from mprrl.domains.maze.schema import tasks  # noqa: F401
from mprrl.learners import rollout

_HERE = Path(__file__).resolve().parent
CODE = {"env": [_HERE / "layouts.py", _HERE / "env.py"], "expert": [_HERE / "expert.py"],
        "oracle": [_HERE / "domain.py", _HERE / "expert.py"],  # oracle_weights: region_prior and cell_of
        "features": [_HERE / "domain.py"]}  # weight_features


def make_env(task, env_cfg, starts="task", render_mode=None):
    """The maze's env: task starts in the left room, demos from every free cell, probes from the cells
    free in every maze (so one reset seed starts a probe in the same place in all of them)."""
    return MazeEnv(task, env_cfg, starts=starts, render_mode=render_mode)


def make_expert(env, demos_cfg, probe=False):
    """BFS to the next cell plus PD, with noise; or (probe) a smoothed random walk that reads only its rng."""
    return MazeExpert(env, demos_cfg, probe=probe)


# ---- where the prior mazes differ: D's split and the region switch ----
def differing_gates(env_cfg, priors):
    """The gate cells (row, col) that are open in some of the prior mazes and shut in others."""
    tuples = np.array([env_cfg.layouts[p] for p in priors])
    cells = layouts.gate_cells(env_cfg.wall_columns, env_cfg.gate_rows)
    return [cell for cell, column in zip(cells, tuples.T) if column.min() != column.max()]


def near_cells(xy, env_cfg, cells):
    """bool [n]: the point xy [n, 2] lies within one cell (Chebyshev) of any of `cells`."""
    rows, cols = env_cfg.grid_shape
    col = np.floor(np.asarray(xy[:, 0], float) + cols / 2)   # PointMaze's 1-m cells, centred on the origin
    row = np.floor(rows / 2 - np.asarray(xy[:, 1], float))
    near = np.zeros(len(col), bool)
    for r, c in cells:
        near |= (np.abs(row - r) <= 1) & (np.abs(col - c) <= 1)
    return near


# m and m/s: replaying a transition in its own maze is exact to 1e-5; a wall that differs moves s' by > 5e-2
SAME_STATE = 1e-3


def next_states(cfg, priors, obs, act):
    """float [n, m, 4]: s' of each transition's (s, a) in each prior maze (the ball's state is all of s)."""
    out = np.empty((len(obs), len(priors), OBS_DIM))
    for j, task in enumerate(priors):
        env = MazeEnv(task, cfg.env)
        out[:, j] = [env.step_from(o, a) for o, a in zip(obs, act)]
        env.close()
    return out


def dynamics_classes(cfg, priors, obs, act, next_obs):
    """int [n, m]: prior mazes that give the same s' from a transition's (s, a) share a class there (the
    index of the first such maze). No (s, a, s') can tell mazes of one class apart: every wall column's gates
    are shared by two of a case's three prior mazes, so even at a differing gate D's exact accuracy is < 1."""
    nxt = next_states(cfg, priors, np.asarray(obs), np.asarray(act))
    same = np.abs(nxt[:, :, None] - nxt[:, None]).max(-1) < SAME_STATE      # [n, m, m]
    return same.argmax(-1)                                                   # first maze alike


def split(cfg, priors, obs, act, next_obs):
    """Transitions whose s' differs between the prior mazes (PointMaze replayed from s with a in each: the
    ball meets a gate open in some and shut in others), and the rest: only the former can tell them apart.
    Within one cell of a differing gate most transitions are free motion, alike in every maze."""
    classes = dynamics_classes(cfg, priors, obs, act, next_obs)
    return (classes != classes[:, :1]).any(1), ("differ", "alike")


def region_switch(env_cfg, target, priors):
    """(west prior, east prior, switch column): the prior whose first wall column's gates are the target's,
    then from the column after that wall on the prior whose second wall column's gates are; None if none."""
    goal = env_cfg.layouts[target]
    west = [p for p in priors if env_cfg.layouts[p][:2] == goal[:2]]
    east = [p for p in priors if env_cfg.layouts[p][2:] == goal[2:]]
    return (west[0], east[0], env_cfg.wall_columns[0] + 1) if west and east else None


def region_prior(env_cfg, target, priors):
    """obs -> the prior the region switch picks at the ball's position (the west prior in cells west of the
    switch column, the east one from it on), or None where region_switch has none: G4's rule, one definition."""
    switch = region_switch(env_cfg, target, priors)
    if switch is None:
        return None
    west, east, column = switch
    return lambda obs: west if cell_of(obs[:2], env_cfg)[1] < column else east


def oracle_weights(cfg, case):
    """The privileged weights of mprrl_oracle_w: obs -> float32 one-hot [m] over cfg.cases[case] on the prior
    region_prior picks there (the domain contract's optional hook); None if the case has no region switch."""
    priors = list(cfg.cases[case])
    choose = region_prior(cfg.env, case, priors)
    if choose is None:
        return None
    return lambda obs: np.eye(len(priors), dtype=np.float32)[priors.index(choose(obs))]


def weight_features(x):
    """The features of the scaled observation x = obs / obs_scale [..., 4] that the learned state weights read
    (mprrl_evidence_w, mprrl_learned_w): the ball's position (x, y) only. Which prior leads on is a question of where the ball is; its velocity would let w(s) learn the local signature of the gate just
    passed (which made the local-evidence rule pick A at T's (2, 5)) instead of a map of the rooms."""
    return x[..., :2]


# ---- the maze's own gates (03b_check_gates.py) ----
def gates(cfg, case, skill_model, reset_seeds):
    """G4, the region switch of the learned priors: the west prior's mean skill in the left room and the east
    prior's from the switch column on, on the target (>= gates.switch_min); and the scripted experts' checks
    of the family (each prior maze's expert, their uniform average and their switch, on the target)."""
    switch = region_switch(cfg.env, case, cfg.cases[case])
    if switch is None:
        return [dict(gate="region switch", case=case, source="no prior matches a wall column", task=case,
                     value=float("nan"), threshold="-", holds=False)]
    west, east, column = switch
    env = MazeEnv(case, cfg.env)
    choose = region_prior(cfg.env, case, cfg.cases[case])
    value = rollout.success_rate(env, rollout.prior_actor(skill_model, choose), reset_seeds)
    env.close()
    g = cfg.gates
    rows = [dict(gate="region switch (priors)", case=case, source=f"{west} | col {column} | {east}", task=case,
                 value=value, threshold=f"≥ {g.switch_min:.2f}", holds=bool(value >= g.switch_min))]
    checks = check_family.scripted_checks(cfg.env, cfg.demos, g.scripted_episodes, g.scripted_episodes,
                                          cases={case: {"priors": cfg.cases[case], "switch": [west, east]}},
                                          switch_column=column)
    for r in checks:
        if r["check"] == "own expert" and r["maze"] != case:
            continue
        rate = r["success"] / r["episodes"]
        expect_success = r["check"] in ("own expert", "region switch")
        bound = g.expert_min if r["check"] == "own expert" else (g.switch_min if expect_success else g.non_target_max)
        rows.append(dict(gate=f"scripted: {r['check']}", case=case, source=r["policy"], task=case, value=rate,
                         threshold=("≥ " if expect_success else "≤ ") + f"{bound:.2f}",
                         holds=bool(rate >= bound if expect_success else rate <= bound)))
    return rows

