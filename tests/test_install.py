"""The kit as outside code uses it: installed (pyproject.toml, `make venv`'s editable install), its gymnasium
ids work from any directory and take env keywords, the maze's as the peg's."""
import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import mprrl.domains.maze.env  # noqa: F401 (registers the maze ids)
from conftest import ROOT


def kit_location():
    """Where this interpreter imports the installed kit from, or None if it is not installed."""
    try:
        importlib.metadata.distribution("mprrl-kit")
    except importlib.metadata.PackageNotFoundError:
        return None
    proc = subprocess.run([sys.executable, "-c", "import mprrl; print(mprrl.__file__)"], cwd="/",
                          capture_output=True, text=True)
    return Path(proc.stdout.strip()).resolve().parent.parent if proc.returncode == 0 else None


def require_installed_kit():
    """CI's venv (made by the Makefile) has the editable install: there a missing one fails, elsewhere it skips."""
    location = kit_location()
    if location == ROOT:
        return
    reason = (f"the kit is not installed in {sys.prefix}" if location is None else
              f"{sys.prefix} imports the kit from {location}, not this checkout") + \
        " (`make venv` installs it: pip install --no-deps -e .)"
    if os.environ.get("CI"):
        pytest.fail(reason)
    pytest.skip(reason)


OUTSIDE = r"""
import gymnasium as gym
import numpy as np
import mprrl.domains.maze.env, mprrl.domains.peg.env  # importing a domain's env module registers its ids

peg = gym.make("mprrl/PegInHoleHexagon-v0", friction=0.7, scaled_obs=True)
obs, _ = peg.reset(seed=0)
peg.step(np.zeros(8, np.float32))
assert peg.unwrapped.cfg.friction == 0.7 and obs.shape == (peg.observation_space.shape[0],)
maze = gym.make("mprrl/PointMazeT-v0", goal_cell=[1, 9])
maze.reset(seed=0)
maze.step(np.zeros(2, np.float32))
assert maze.unwrapped.goal_cell == (1, 9)
print("ok", mprrl.domains.peg.env.__file__)
"""


def test_ids_work_from_outside_the_repository(tmp_path):
    require_installed_kit()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", OUTSIDE], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("ok ") and Path(proc.stdout.split()[1]).resolve().is_relative_to(ROOT)


def test_maze_ids_take_env_keywords_validated_as_params_yaml():
    env = gym.make("mprrl/PointMazeT-v0", goal_cell=[1, 9], start_noise=0.0)
    assert env.unwrapped.goal_cell == (1, 9) and env.unwrapped.cfg.start_noise == 0.0
    obs, _ = env.reset(seed=0)
    xy = obs[:2].astype(float)
    assert abs(xy - env.unwrapped.cell_xy(env.unwrapped.cell_of(xy))).max() < 1e-6  # no noise: a cell's centre
    env.close()
    with pytest.raises(ValueError, match="unknown key 'env.goal_cel'"):
        gym.make("mprrl/PointMazeT-v0", goal_cel=[1, 9])
    with pytest.raises(ValueError, match="goal cell .* is a wall cell"):
        gym.make("mprrl/PointMazeT-v0", goal_cell=[3, 4])


GYM_IDIOM = r"""
import sys
import gymnasium as gym
import mprrl
gym.register_envs(mprrl)  # the gymnasium 1.x idiom: importing the package registered the ids
assert not {"pybullet", "mujoco", "torch"} & set(sys.modules), "import mprrl loaded a simulator or torch"
maze = gym.make("mprrl/PointMazeT-v0")
maze.reset(seed=0)
peg = gym.make("mprrl/PegInHoleSquare-v0", scaled_obs=True)
peg.reset(seed=0)
print("ok", maze.spec.max_episode_steps, peg.spec.max_episode_steps)
"""


def test_import_mprrl_registers_the_ids_lazily_from_anywhere(tmp_path):
    """`import mprrl; gym.register_envs(mprrl); gym.make(...)` as with ale_py and gymnasium_robotics: the ids are
    registered at import with lazy entry points, so no simulator loads until an id is made."""
    require_installed_kit()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", GYM_IDIOM], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and proc.stdout.startswith("ok"), proc.stderr[-2000:]
