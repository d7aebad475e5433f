"""The scripted expert: succeeds, searches when its hole estimate is off, varies its impedance.

The >= 90% success rate per shape on the default profile is measured by stage 01 (its summary.csv,
on seeds derived from the master seed, never the small seeds used here).
"""
import math

import numpy as np
import pytest

from infra import config
from domains.peg import shapes
from domains.peg.env import PegInHoleEnv
from domains.peg.expert import ScriptedExpert, nearest_symmetric_yaw

CFG = config.load()


def run(env, expert, seed):
    obs, _ = env.reset(seed=seed)
    expert.reset(np.random.default_rng(seed))
    phases, actions, info, done = [], [], {}, False
    while not done:
        action = expert.act(obs)
        assert action.dtype == np.float32 and action.shape == (8,) and np.all(np.abs(action) <= 1)
        obs, _, terminated, truncated, info = env.step(action)
        phases.append(expert.phase)
        actions.append(action)
        done = terminated or truncated
    return info["success"], phases, np.array(actions)


@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_expert_succeeds_within_the_episode(shape):
    env = PegInHoleEnv(shape)
    expert = ScriptedExpert(env, CFG.demos)
    lengths = []
    for seed in range(3):
        success, phases, _ = run(env, expert, seed)
        assert success, (shape, seed, "".join(p[0] for p in phases))
        lengths.append(len(phases))
    assert max(lengths) < CFG.env.episode_steps
    env.close()


def test_expert_turns_to_its_own_shapes_nearest_fit():
    """From a 50 deg offset each shape's expert turns elsewhere (square 90, hexagon 60, triangle 0,
    circle stays) and inserts: the initial yaw range is what makes the shapes' tasks differ."""
    start = math.radians(50)
    goals = {"square": math.pi / 2, "hexagon": math.pi / 3, "triangle": 0.0, "circle": start}
    for shape, goal in goals.items():
        env = PegInHoleEnv(shape)
        expert = ScriptedExpert(env, CFG.demos)
        env.reset(seed=0)
        env.sim.reset(env.sim.hole_pos + [0.005, 0.0, CFG.env.init_height], start)
        obs = env._obs()
        expert.reset(np.random.default_rng(0))
        for _ in range(CFG.env.episode_steps):
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            if terminated or truncated:
                break
        assert info["success"], shape
        assert expert.yaw_goal == pytest.approx(goal, abs=1e-3)
        assert obs[17] == pytest.approx(goal, abs=0.1), shape     # inserted at that yaw
        env.close()


def test_expert_searches_when_its_estimate_is_off_and_varies_stiffness():
    """With a large hole-position error it gets stuck on the rim, spirals, and still inserts."""
    demos = config.load(overrides={"demos": {"estimate_error": 0.005, "action_noise": 0.0,
                                             "stiffness_noise": 0.0}}).demos
    env = PegInHoleEnv("square")
    expert = ScriptedExpert(env, demos)
    searched = 0
    for seed in range(4):
        success, phases, actions = run(env, expert, seed)
        assert success and phases[0] == "approach" and phases[-1] == "insert"
        searched += "search" in phases
        stiff_approach = actions[[p == "approach" for p in phases], 4].mean()
        stiff_insert = actions[[p == "insert" for p in phases], 4].mean()
        assert stiff_approach > stiff_insert + 0.5        # stiff approaching, compliant inserting
    assert searched >= 1
    env.close()


def test_same_rng_same_demo():
    env = PegInHoleEnv("hexagon")
    expert = ScriptedExpert(env, CFG.demos)
    a = run(env, expert, 11)[2]
    b = run(env, expert, 11)[2]
    assert np.array_equal(a, b)
    env.close()


def test_nearest_symmetric_yaw():
    assert nearest_symmetric_yaw(0.9, "square") == pytest.approx(math.pi / 2)
    assert nearest_symmetric_yaw(0.7, "square") == 0
    assert nearest_symmetric_yaw(0.7, "hexagon") == pytest.approx(math.pi / 3)
    assert nearest_symmetric_yaw(-1.2, "triangle") == pytest.approx(-2 * math.pi / 3)
    assert nearest_symmetric_yaw(0.3, "triangle") == 0
    assert nearest_symmetric_yaw(0.7, "circle") == 0.7


class ObservationOnly:
    """What the expert may read of an env: its settings, shape, setpoint and stiffness map. No sim,
    no hole position: with this stand-in the expert must act exactly as with the real env."""

    def __init__(self, env):
        self.cfg, self.shape, self.setpoint, self.stiffness_action = env.cfg, env.shape, env.setpoint, env.stiffness_action


@pytest.mark.parametrize("probe", [False, True])
def test_expert_acts_on_the_observation_and_setpoint_only(probe):
    env = PegInHoleEnv("hexagon")
    real, blind = ScriptedExpert(env, CFG.demos, probe), ScriptedExpert(ObservationOnly(env), CFG.demos, probe)
    obs, _ = env.reset(seed=11)
    real.reset(np.random.default_rng(7))
    blind.reset(np.random.default_rng(7))
    for _ in range(40):
        action = real.act(obs)
        np.testing.assert_array_equal(blind.act(obs), action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    env.close()


def test_probe_commands_the_same_in_every_shape_until_the_dynamics_differ():
    """Same reset seed and rng: the probe's first actions are identical across shapes (its yaw goal
    does not depend on the shape), and its yaw goal lies in the initial yaw range."""
    first = {}
    for shape in shapes.SHAPES:
        env = PegInHoleEnv(shape)
        expert = ScriptedExpert(env, CFG.demos, probe=True)
        obs, _ = env.reset(seed=4)
        expert.reset(np.random.default_rng(4))
        assert abs(expert.yaw_goal) <= CFG.env.init_yaw_range
        first[shape] = expert.act(obs)
        env.close()
    for shape in shapes.SHAPES:
        np.testing.assert_allclose(first[shape], first["circle"], atol=1e-5)
