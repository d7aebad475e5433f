"""The maze family's scripted expert and the shared probe policy (docs/method.md, "The family and the cases").

Expert: BFS over ONE maze's grid (the maze it is the expert of, which need not be the maze it runs
in) gives the next cell towards the goal from the ball's cell; a PD law on position drives the ball
to that cell's centre (to the goal's centre in the goal cell): a = kp * (target - xy) - kd * v, plus
Gaussian noise of std demos.action_noise, clipped to [-1, 1]. The noiseless action is a function of
the observation alone (and the grid it knows), so the priors can learn it from (state, action) pairs.
Run in another maze it pushes into the walls its own maze lacks and stalls there: the family's check
that no single prior solves the target.

Composed experts (the family's checks, for the gate table): `switched_policy` uses one grid's policy
west of a column and another's from it on (the region switch), `average_policy` the uniform mean
of several. `MazeExpert(env, demos_cfg, policy=...)` adds the noise to any of them.

Probe (probe=True): the dynamics discriminator's shared probe policy, an Ornstein-Uhlenbeck force
a_t = rho a_{t-1} + sqrt(1 - rho^2) * probe_action_std * eps_t, rho = exp(-1 / probe_corr_steps),
clipped to [-1, 1]. It reads nothing but its rng, so the same rng seed commands the same actions in
every maze, and transitions differ only where the walls do. The persistence (probe_corr_steps actions)
is long enough for a push to carry the ball across a cell into a wall or through a gate.
"""
import numpy as np

from mprrl.domains.maze import layouts


def layout_grid(layout, env_cfg):
    """A grid from a maze name in env_cfg.layouts or a gate tuple, with the family's geometry."""
    gates = env_cfg.layouts[layout] if isinstance(layout, str) else layout
    c = env_cfg
    return layouts.build_grid(gates, c.grid_shape, c.wall_columns, c.gate_rows, c.fins)


def cell_centre(cell, env_cfg):
    """PointMaze's centre (x, y) of cell (row, col) (1-m cells, origin at the grid's centre)."""
    rows, cols = env_cfg.grid_shape
    return np.array([cell[1] + 0.5 - cols / 2, rows / 2 - cell[0] - 0.5])


def cell_of(xy, env_cfg):
    """(row, col) of the cell containing xy (PointMaze's cell_xy_to_rowcol)."""
    rows, cols = env_cfg.grid_shape
    return int(np.floor(rows / 2 - xy[1])), int(np.floor(xy[0] + cols / 2))


def pd_action(obs, target, demos_cfg):
    """PD on position towards target (x, y), clipped to the action range."""
    a = demos_cfg.pd_kp * (np.asarray(target) - obs[:2]) - demos_cfg.pd_kd * obs[2:4]
    return np.clip(a, -1.0, 1.0)


def grid_policy(grid, env_cfg, demos_cfg):
    """The noiseless expert of `grid`: obs -> action (BFS next cell, PD on its centre)."""
    goal = tuple(env_cfg.goal_cell)
    dist = layouts.bfs_distance(grid, goal)
    goal_xy = cell_centre(goal, env_cfg)

    def policy(obs):
        cell = cell_of(obs, env_cfg)
        target = goal_xy if cell == goal else cell_centre(layouts.next_cell(dist, cell), env_cfg)
        return pd_action(np.asarray(obs, dtype=np.float64), target, demos_cfg)
    return policy


def switched_policy(first, second, switch_column, env_cfg):
    """`first` while the ball's cell is west of switch_column, `second` from it on (region switch)."""
    def policy(obs):
        return (first if cell_of(obs, env_cfg)[1] < switch_column else second)(obs)
    return policy


def average_policy(policies):
    """The uniform mean of several policies' noiseless actions."""
    def policy(obs):
        return np.mean([p(obs) for p in policies], axis=0)
    return policy


class MazeExpert:
    """reset(rng) / act(obs): the stage-01 interface (as the peg's ScriptedExpert).

    policy: a noiseless obs -> action function (default: the expert of env's own maze);
    probe=True: the shared probe policy instead (see the module docstring).
    """

    def __init__(self, env, demos_cfg, probe=False, policy=None):
        self.c, self.probe = demos_cfg, probe
        self.policy = policy or grid_policy(env.grid, env.cfg, demos_cfg)
        self.rng, self.u = None, np.zeros(2)

    def reset(self, rng):
        """Start an episode; rng (numpy Generator) draws all of its noise (the probe: its actions)."""
        self.rng = rng
        if self.probe:
            self.u = rng.normal(0.0, self.c.probe_action_std, 2)   # the OU's stationary law

    def act(self, obs):
        if self.probe:
            rho = np.exp(-1.0 / self.c.probe_corr_steps)
            self.u = rho * self.u + np.sqrt(1 - rho ** 2) * self.c.probe_action_std * self.rng.normal(size=2)
            return np.clip(self.u, -1.0, 1.0)
        a = self.policy(obs) + self.rng.normal(0.0, self.c.action_noise, 2)
        return np.clip(a, -1.0, 1.0)


def switched_expert(env, first_layout, second_layout, switch_column, demos_cfg):
    """The region switch as an expert: first_layout's expert west of switch_column, second's from it on."""
    c = env.cfg
    first = grid_policy(layout_grid(first_layout, c), c, demos_cfg)
    second = grid_policy(layout_grid(second_layout, c), c, demos_cfg)
    return MazeExpert(env, demos_cfg, policy=switched_policy(first, second, switch_column, c))


def average_expert(env, layout_names, demos_cfg):
    """The uniform average of several mazes' experts' noiseless actions, plus one noise draw."""
    c = env.cfg
    pols = [grid_policy(layout_grid(n, c), c, demos_cfg) for n in layout_names]
    return MazeExpert(env, demos_cfg, policy=average_policy(pols))


def layout_expert(env, layout, demos_cfg):
    """The expert of maze `layout` (a name or gate tuple) acting in env (possibly another maze)."""
    return MazeExpert(env, demos_cfg, policy=grid_policy(layout_grid(layout, env.cfg), env.cfg, demos_cfg))
