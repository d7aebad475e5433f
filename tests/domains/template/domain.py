"""A template domain with only the required hooks (README "Adding a domain"): a point on a plane, pushed towards a
goal; the tasks differ in dynamics only, each turning the action by its own angle before it moves the point."""
from pathlib import Path

import gymnasium as gym
import numpy as np

from template.schema import TASKS  # noqa: F401 (the interface)

OBS_DIM, ACT_DIM = 2, 2
GOAL, RADIUS = np.array([1.0, 0.0]), 0.15
CODE = {"env": [Path(__file__)], "expert": [Path(__file__)]}


def obs_scale(env_cfg):
    return np.ones(OBS_DIM, np.float32)


def turn(task):
    angle = np.deg2rad(float(task[1:]))
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


class PointEnv(gym.Env):
    EPISODE_INFO = ("distance_to_goal",)
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task, env_cfg, render_mode=None):
        self.task, self.cfg, self.render_mode, self.turn = task, env_cfg, render_mode, turn(task)
        self.observation_space = gym.spaces.Box(-5.0, 5.0, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = self.np_random.uniform(-0.05, 0.05, 2), 0
        return self.pos.astype(np.float32), {}

    def step(self, action):
        self.pos = self.pos + self.cfg.step_size * self.turn @ np.clip(np.asarray(action, float), -1, 1)
        self.t += 1
        distance = float(np.linalg.norm(self.pos - GOAL))
        success = distance < RADIUS
        info = {"success": success, "distance_to_goal": distance}
        return self.pos.astype(np.float32), float(-distance), success, self.t >= self.cfg.episode_steps, info

    def render(self, width=64, height=64):
        image = np.full((height, width, 3), 255, np.uint8)
        col, row = (np.clip((self.pos + 2) / 4, 0, 0.999) * [width, height]).astype(int)
        image[max(row - 2, 0):row + 2, max(col - 2, 0):col + 2] = (0, 0, 200)
        return image


class Expert:
    """Pushes straight at the goal through the task's turn, with noise; the probe pushes at random."""

    def __init__(self, env, probe):
        self.env, self.probe = env, probe

    def reset(self, rng):
        self.rng = rng

    def act(self, obs):
        if self.probe:
            return self.rng.uniform(-1, 1, ACT_DIM).astype(np.float32)
        push = self.env.turn.T @ (GOAL - obs) / max(np.linalg.norm(GOAL - obs), 1e-6)
        return np.clip(push + self.rng.normal(0, 0.1, ACT_DIM), -1, 1).astype(np.float32)


def make_env(task, env_cfg, starts="task", render_mode=None):
    return PointEnv(task, env_cfg, render_mode)


def make_expert(env, demos_cfg, probe=False):
    return Expert(env, probe)


def split(cfg, priors, obs, act, next_obs):
    """Every push moves the point differently in each task; a push of nothing moves it alike in all."""
    return np.linalg.norm(np.asarray(act), axis=1) > 1e-3, ("pushed", "still")
