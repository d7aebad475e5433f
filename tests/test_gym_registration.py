"""The environment as outside code uses it: registered ids, the scaled observation, the TimeLimit
wrapper, vector envs, and generated assets that stay out of the repository."""
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from mprrl import config
from mprrl.learners import nets
from mprrl.domains.peg import shapes
from mprrl.domains.peg.env import ENV_ID, OBS_DIM, OBS_SCALE, SHAPE_IDS, PegInHoleEnv
from conftest import ROOT

CFG = config.load()
IDS = [(ENV_ID, {"shape": "hexagon"}, "hexagon")] + [(env_id, {}, shape) for shape, env_id in SHAPE_IDS.items()]


@pytest.mark.parametrize("scaled_obs", [False, True])
@pytest.mark.parametrize("env_id, kwargs, shape", IDS, ids=[i for i, _, _ in IDS])
def test_every_registered_id_passes_check_env(env_id, kwargs, shape, scaled_obs):
    env = gym.make(env_id, render_mode="rgb_array", scaled_obs=scaled_obs, **kwargs)
    assert env.spec.max_episode_steps == CFG.env.episode_steps == env.unwrapped.cfg.episode_steps
    assert env.unwrapped.shape == shape
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the unbounded-Box and wrapped-env notices are not errors
        check_env(env)
    env.close()


def test_scaled_observation_is_the_raw_one_divided_by_the_scales():
    raw_env = gym.make(ENV_ID, shape="triangle")
    scaled_env = gym.make(ENV_ID, shape="triangle", scaled_obs=True)
    raw, _ = raw_env.reset(seed=4)
    scaled, _ = scaled_env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(15):
        assert scaled.dtype == np.float32 and scaled.shape == (OBS_DIM,) and scaled in scaled_env.observation_space
        np.testing.assert_allclose(scaled, raw.astype(np.float64) / OBS_SCALE.astype(np.float64), rtol=1e-6, atol=0)
        # the kit's networks divide by the same scales inside (nets.Scaled with in_scale=OBS_SCALE)
        inside = nets.Scaled(torch.nn.Identity(), OBS_SCALE)(torch.as_tensor(raw)[None])[0].numpy()
        np.testing.assert_array_equal(inside, scaled)
        action = rng.uniform(-1, 1, 8).astype(np.float32)
        raw, r_raw, *_ = raw_env.step(action)
        scaled, r_scaled, *_ = scaled_env.step(action)
        assert r_raw == r_scaled  # only the observation changes
    raw_env.close()
    scaled_env.close()


def test_time_limit_and_the_envs_own_truncation_agree():
    env = gym.make(ENV_ID, shape="circle")
    env.reset(seed=0)
    for t in range(1, CFG.env.episode_steps + 1):
        _, _, terminated, truncated, _ = env.step(np.zeros(8, np.float32))
        assert not terminated and truncated == (t == CFG.env.episode_steps)
    assert env.unwrapped.t == env.unwrapped.cfg.episode_steps  # the env's own truncation step
    env.close()
    short = gym.make(ENV_ID, shape="circle", episode_steps=7, max_episode_steps=7)  # both, as documented
    short.reset(seed=0)
    flags = [short.step(np.zeros(8, np.float32))[3] for _ in range(7)]
    assert flags == [False] * 6 + [True] and short.unwrapped.t == 7
    short.close()


def test_vector_env():
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", shape="hexagon", scaled_obs=True)
    obs, info = envs.reset(seed=[1, 2])
    assert obs.shape == (2, OBS_DIM) and not np.array_equal(obs[0], obs[1])
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs.shape == (2, OBS_DIM) and reward.shape == (2,) and info["success"].shape == (2,)
    envs.close()


def test_default_geometry_uses_the_committed_assets():
    for shape in shapes.SHAPES:
        assert shapes.asset_dir(shape, CFG.env).parent == shapes.ASSETS


READ_ONLY_RUN = r"""
import os, sys
root = os.path.realpath(sys.argv[1])

def inside(path):
    if not isinstance(path, (str, bytes, os.PathLike)):
        return False
    return os.path.realpath(os.fsdecode(path)).startswith(root + os.sep)

def read_only_checkout(event, args):  # any write below the repository fails, as on a read-only mount
    if event == "open":
        path, mode, flags = args
        writes = any(c in mode for c in "wax+") if mode else bool(flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT))
        paths = [path] if writes else []
    else:
        paths = {"os.mkdir": args[:1], "os.rename": args[:2], "os.replace": args[:2], "os.remove": args[:1],
                 "os.rmdir": args[:1], "os.chmod": args[:1]}.get(event, [])
    if any(inside(p) for p in paths):
        raise PermissionError(f"{event} below the repository: {paths}")

sys.addaudithook(read_only_checkout)
sys.path.insert(0, root)
import numpy as np
from mprrl.domains.peg.env import PegInHoleEnv
for shape, overrides in [("hexagon", {}), ("square", {"clearance": 0.0005})]:
    env = PegInHoleEnv(shape, **overrides)
    env.reset(seed=0)
    env.step(np.zeros(8, np.float32))
    print(shape, env.sim.hole, env.cfg.clearance)
    env.close()
"""


def test_geometry_override_writes_nothing_in_the_repository(tmp_path):
    cache = tmp_path / "cache"
    env = dict(os.environ, MPRRL_ASSET_CACHE=str(cache), PYTHONDONTWRITEBYTECODE="1")
    before = sorted(p.relative_to(ROOT) for p in (ROOT / "domains").rglob("*") if "__pycache__" not in p.parts)
    proc = subprocess.run([sys.executable, "-c", READ_ONLY_RUN, str(ROOT)], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "square" in proc.stdout and "0.0005" in proc.stdout
    after = sorted(p.relative_to(ROOT) for p in (ROOT / "domains").rglob("*") if "__pycache__" not in p.parts)
    assert after == before
    made = shapes.asset_dir("square", config.load(overrides=["env.clearance=0.0005"]).env, root=cache)
    assert (made / "robot.urdf").exists() and (cache / "panda_meshes" / "LICENSE.txt").exists()
    assert made.parent == cache and sorted(p.name for p in cache.iterdir()) == ["panda_meshes", made.name]
    committed = shapes.asset_dir("square", CFG.env) / "hole.urdf"
    assert (made / "hole.urdf").read_text() != committed.read_text()  # the override's own hole
