"""MazeEnv: one maze of the family (docs/method.md) on Gymnasium-Robotics' PointMaze (MuJoCo, CPU).

PointMaze builds the MuJoCo model from our `maze_map` (1-m cells, PointMaze's maze_size_scaling = 1;
cell (row, col) has its centre at x = col + 0.5 - cols / 2, y = rows / 2 - row - 0.5) and its ball
(radius 0.1 m, 4.19 kg, motors of gear 100: action 1 = 100 N; velocity clipped to +-5 m/s before
every physics step; physics step 0.01 s, PointMaze's frame_skip 1). It runs headless: MuJoCo's
renderer is created lazily by gymnasium and never used here.

Action (2,) in [-1, 1]: the force on the ball, held for `env.action_repeat` physics steps. Each
    physics step is exactly PointEnv.step's (clip the action, clip the velocity, mj_step) without its
    redundant mj_forward / mj_rnePostConstraint (tests/test_maze.py checks the states are identical).
Observation (4,) float32: x, y (m), vx, vy (m/s). The goal is fixed per family, so it is left out.
Reward: 1 on success (ball centre within SUCCESS_RADIUS of the goal cell's centre, PointMaze's
    own threshold), which terminates the episode; else 0. Truncated after `env.episode_steps` actions
    (`env.probe_steps` with probe starts: short probes spend their steps at the gates they start beside).
Starts (`starts`): "task": a cell of the left room's column env.start_column; "demos": any free cell
    of this maze but the goal; "probe": any cell free in every maze of the family, beside a wall column
    (so that the probe's pushes meet the gates, where the mazes differ) and not the goal, drawn from the
    same ordered list in every maze, so one reset seed gives one start in all of them. The
    start is the cell's centre plus uniform noise of +-env.start_noise m in x and y (PointMaze's
    position_noise_range, 0.25), drawn from the env's seeded np_random: same seed, same trajectory.
    reset(options={"reset_cell": (row, col)}) starts in a given free cell (same noise).
info: "success" (bool), "distance_to_goal" (m), "cell" (row, col) of the ball's centre.
Registration: importing this module registers ENV_ID ("mprrl/PointMaze-v0", the maze as keyword `task`)
    and one id per maze ("mprrl/PointMazeT-v0", ...) with params.yaml's maze env section; register_envs
    (env_cfg) replaces them with another section's. Other keywords of gymnasium.make override keys of
    that section (goal_cell=[1, 9], start_noise=0.1, ...), as the peg's ids take theirs.
render(): an RGB uint8 image of the grid, the goal's success disc and the ball, drawn with numpy
    (no OpenGL; ~0.4 ms at 32 px per cell).
"""
import contextlib
import os
import types

import gymnasium as gym
import mujoco
import numpy as np

from mprrl.domains.maze import layouts
from mprrl.domains.maze.ids import (ENV_ID, env_config, maze_ids, register_envs,  # noqa: F401 (the ids)
                                     register_from_params)
from mprrl.infra import config
from mprrl.infra.quiet import import_quietly

# Gymnasium-Robotics prints a notice about its Adroit-hand envs (not used here) on every import
import_quietly("gymnasium_robotics", "AdroitHandRelocateDense-v1, AdroitHandHammerDense-v1")
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv  # noqa: E402

SUCCESS_RADIUS = 0.45        # m, PointMaze's hard-coded success distance (maze_v4.MazeEnv.compute_terminated)
VELOCITY_CLIP = 5.0          # m/s, PointMaze's PointEnv._clip_velocity
STARTS = ("task", "demos", "probe")
OBS_DIM, ACT_DIM = 4, 2


def as_cfg(cfg):
    """An attribute-access view of a mapping (dicts from YAML); namespaces pass through."""
    return types.SimpleNamespace(**cfg) if isinstance(cfg, dict) else cfg


def obs_scale(env_cfg):
    """Fixed O(1) scales of the observation: half the maze's size for x, y and
    env.velocity_scale (the expert's measured velocity std) for vx, vy."""
    rows, cols = env_cfg.grid_shape
    v = env_cfg.velocity_scale
    return np.array([cols / 2, rows / 2, v, v], dtype=np.float32)


class MazeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    EPISODE_INFO = ("distance_to_goal",)  # what stage 04 logs of an episode's last info besides success (m)

    def __init__(self, task, env_cfg, starts="task", render_mode=None):
        if starts not in STARTS:
            raise ValueError(f"unknown starts {starts!r}; expected one of {STARTS}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only None and 'rgb_array' (no OpenGL)")
        self.cfg = c = as_cfg(env_cfg)
        self.task, self.starts, self.render_mode = task, starts, render_mode
        self.grid = layouts.maze_grid(task, c)
        self.goal_cell = tuple(int(v) for v in c.goal_cell)
        self.start_cells = self._start_cells()
        self.max_steps = c.probe_steps if starts == "probe" else c.episode_steps
        self.pm = PointMazeEnv(maze_map=self.grid, continuing_task=False, reward_type="sparse")
        with contextlib.suppress(FileNotFoundError):
            os.remove(self.pm.tmp_xml_file_path)       # PointMaze leaves its generated MJCF in /tmp
        self.pm.position_noise_range = 0.0             # the start noise is drawn here (start_noise)
        self.model, self.data = self.pm.point_env.model, self.pm.point_env.data
        blocks = sum(n.startswith("block_") for n in self.pm._model_names.geom_names)
        if blocks != sum(map(sum, self.grid)):
            raise RuntimeError("PointMaze's model does not match the grid (temporary MJCF overwritten?)")
        self.goal_xy = self.cell_xy(self.goal_cell)
        self.metadata = dict(self.metadata, render_fps=round(1 / self.dt))
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.t, self._background = 0, None

    # ---- geometry ----
    @property
    def dt(self):
        """Seconds per action: PointMaze's physics step (0.01 s) times action_repeat."""
        return float(self.model.opt.timestep) * self.cfg.action_repeat

    def cell_xy(self, cell):
        """Centre (x, y) in m of cell (row, col): PointMaze's own mapping."""
        return self.pm.maze.cell_rowcol_to_xy(np.asarray(cell)).astype(np.float64)

    def cell_of(self, xy):
        """(row, col) of the cell containing point xy."""
        r, c = self.pm.maze.cell_xy_to_rowcol(np.asarray(xy, dtype=np.float64))
        return int(r), int(c)

    def _start_cells(self):
        c, goal = self.cfg, self.goal_cell
        if self.starts == "task":
            cells = layouts.start_cells(self.grid, c.start_column)
        elif self.starts == "demos":
            cells = layouts.free_cells(self.grid)
        else:
            cells = layouts.common_free_cells(list(layouts.family_grids(c).values()))
            cells = layouts.beside_walls(cells, c.wall_columns)
        return [cell for cell in cells if cell != goal]

    # ---- gymnasium API ----
    def _obs(self):
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float32)

    def _info(self):
        xy = self.data.qpos[:2]
        d = float(np.linalg.norm(xy - self.goal_xy))
        return {"success": d <= SUCCESS_RADIUS, "distance_to_goal": d, "cell": self.cell_of(xy)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        rng, options = self.np_random, options or {}
        if options.get("reset_cell") is not None:
            cell = layouts.check_free(self.grid, options["reset_cell"], "reset cell")
        else:
            cell = self.start_cells[int(rng.integers(len(self.start_cells)))]
        xy = self.cell_xy(cell) + rng.uniform(-self.cfg.start_noise, self.cfg.start_noise, 2)
        self.pm.reset(options={"goal_cell": np.array(self.goal_cell), "reset_cell": np.array(cell)})
        self.data.qpos[:2], self.data.qvel[:] = xy, 0.0
        mujoco.mj_forward(self.model, self.data)
        self.t = 0
        return self._obs(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(ACT_DIM)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"non-finite action {a}")
        m, d = self.model, self.data
        d.ctrl[:] = np.clip(a, -1.0, 1.0)
        for _ in range(self.cfg.action_repeat):     # PointEnv.step, one physics step each
            np.clip(d.qvel, -VELOCITY_CLIP, VELOCITY_CLIP, out=d.qvel)
            mujoco.mj_step(m, d)
        self.t += 1
        info = self._info()
        truncated = self.t >= self.max_steps and not info["success"]
        return self._obs(), float(info["success"]), info["success"], truncated, info

    def step_from(self, obs, action):
        """The observation one action after state `obs` (x, y, vx, vy: the ball's whole state), in this maze;
        the env's own state and step count are left as they are."""
        m, d = self.model, self.data
        saved = d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()
        d.qpos[:2], d.qvel[:2] = np.asarray(obs, dtype=np.float64)[:2], np.asarray(obs, dtype=np.float64)[2:4]
        d.ctrl[:] = np.clip(np.asarray(action, dtype=np.float64).reshape(ACT_DIM), -1.0, 1.0)
        for _ in range(self.cfg.action_repeat):     # as step()
            np.clip(d.qvel, -VELOCITY_CLIP, VELOCITY_CLIP, out=d.qvel)
            mujoco.mj_step(m, d)
        next_obs = self._obs()
        d.qpos[:], d.qvel[:], d.ctrl[:] = saved
        mujoco.mj_forward(m, d)
        return next_obs

    def render(self, width=None, height=None, cell_px=32):
        """RGB (rows * cell_px, cols * cell_px, 3) uint8: walls, the goal's success disc, the ball. width and
        height (the peg's signature, stage 05's GIF panels) pick the largest cells that fit in them."""
        if width is not None:
            rows, cols = len(self.grid), len(self.grid[0])
            cell_px = max(4, min(width // cols, (height or width) // rows))
        if self._background is None or self._background.shape[0] != len(self.grid) * cell_px:
            self._background = self._draw_background(cell_px)
        img = self._background.copy()
        paint_disc(img, self._pixel(self.data.qpos[:2], cell_px), 0.2 * cell_px, (40, 160, 60))
        return img

    def _pixel(self, xy, cell_px):
        rows, cols = len(self.grid), len(self.grid[0])
        return (xy[0] + cols / 2) * cell_px, (rows / 2 - xy[1]) * cell_px

    def _draw_background(self, cell_px):
        grid = np.asarray(self.grid)
        img = np.where(grid[..., None] == 1, np.uint8([110, 80, 50]), np.uint8([235, 235, 225]))
        img = np.repeat(np.repeat(img.astype(np.uint8), cell_px, 0), cell_px, 1)
        img[::cell_px], img[:, ::cell_px] = img[::cell_px] * 0.9, img[:, ::cell_px] * 0.9   # cell lines
        paint_disc(img, self._pixel(self.goal_xy, cell_px), SUCCESS_RADIUS * cell_px, (220, 70, 60))
        return img

    def close(self):
        self.pm.close()


def paint_disc(img, centre, radius, colour):
    """Fill a disc (pixel centre (u, v) = (column, row), radius in pixels) in place; clipped to img."""
    u, v = centre
    r0, r1 = max(int(v - radius), 0), min(int(v + radius) + 2, img.shape[0])
    c0, c1 = max(int(u - radius), 0), min(int(u + radius) + 2, img.shape[1])
    yy, xx = np.mgrid[r0:r1, c0:c1]
    mask = (xx + 0.5 - u) ** 2 + (yy + 0.5 - v) ** 2 <= radius ** 2
    img[r0:r1, c0:c1][mask] = colour


# ---- gymnasium registration ----
def make_env(task, env_cfg, starts="task", render_mode=None, **overrides):
    """The registered ids' entry point. Other keywords override keys of the env section, validated as
    params.yaml's are: gymnasium.make("mprrl/PointMazeT-v0", goal_cell=[1, 9]) (with episode_steps, pass
    max_episode_steps equal to it, as for the peg's ids)."""
    if overrides:
        env_cfg = env_config({**vars(as_cfg(env_cfg)), **overrides})
    return MazeEnv(task, env_cfg, starts=starts, render_mode=render_mode)


register_from_params()  # importing the env module registers its ids, as `import mprrl` does
