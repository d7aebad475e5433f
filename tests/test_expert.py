"""The scripted experts: succeed, search when the hole estimate is off, vary their impedance; the field
expert (the default) is a stationary policy of the observation and setpoint, the spiral one (v1, v2) stays.

The >= 90% success rate per shape on the default profile is measured by stage 01 (its summary.csv,
on seeds derived from the master seed, never the small seeds used here).
"""
import math

import numpy as np
import pytest

from mprrl import config
from mprrl.domains.peg import domain, shapes
from mprrl.domains.peg.env import PegInHoleEnv
from mprrl.domains.peg.expert import (FieldExpert, ScriptedExpert, field_action, field_mode, nearest_symmetric_yaw,
                               spiral_field)

CFG = config.load()
SPIRAL = config.load(overrides=["demos.expert=spiral"]).demos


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


@pytest.mark.parametrize("kind", ["field", "spiral"])
def test_expert_turns_to_its_own_shapes_nearest_fit(kind):
    """From a 50 deg offset each shape's expert turns elsewhere (square 90, hexagon 60, triangle 0,
    circle stays) and inserts: the initial yaw range is what makes the shapes' tasks differ."""
    start = math.radians(50)
    goals = {"square": math.pi / 2, "hexagon": math.pi / 3, "triangle": 0.0, "circle": start}
    for shape, goal in goals.items():
        env = PegInHoleEnv(shape)
        expert = domain.make_expert(env, SPIRAL if kind == "spiral" else CFG.demos)
        env.reset(seed=0)
        env.sim.reset(env.sim.hole_pos + [0.005, 0.0, CFG.env.init_height], start)
        obs = env._obs()
        expert.reset(np.random.default_rng(0))
        for _ in range(CFG.env.episode_steps):
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            if terminated or truncated:
                break
        assert info["success"], shape
        if kind == "spiral":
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


@pytest.mark.parametrize("kind, probe", [("spiral", False), ("spiral", True), ("field", False)])
def test_expert_acts_on_the_observation_and_setpoint_only(kind, probe):
    env = PegInHoleEnv("hexagon")
    demos = SPIRAL if kind == "spiral" else CFG.demos
    real, blind = domain.make_expert(env, demos, probe), domain.make_expert(ObservationOnly(env), demos, probe)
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


# ---- the field expert: stationary, succeeds; the spiral one stays selectable ----
NOISELESS = config.load(overrides={"demos": {"action_noise": 0.0, "stiffness_noise": 0.0}}).demos


class Replay:
    """An env stand-in whose setpoint is set by hand: to feed the expert a recorded (obs, setpoint)."""

    def __init__(self, env):
        self.cfg, self.shape, self.stiffness_action, self.sp = env.cfg, env.shape, env.stiffness_action, None

    def setpoint(self):
        return self.sp


def record(env, expert, seed, steps):
    """(obs, setpoint, action) of the first `steps` actions of an episode from reset seed `seed`."""
    obs, _ = env.reset(seed=seed)
    expert.reset(np.random.default_rng(seed))
    rows = []
    for _ in range(steps):
        sp = tuple(np.copy(v) for v in env.setpoint())
        action = expert.act(obs)
        rows.append((obs, sp, action))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return rows


def test_field_expert_action_is_a_function_of_the_observation_and_setpoint():
    """Recorded (obs, setpoint) pairs of one episode, replayed in reverse order into an expert that has
    just run another episode, give the recorded noiseless actions: no phase, counter or angle is kept."""
    env = PegInHoleEnv("square")
    rows = record(env, FieldExpert(env, NOISELESS), seed=5, steps=60)
    replay = Replay(env)
    used = FieldExpert(replay, NOISELESS)
    used.reset(np.random.default_rng(1))
    for obs, sp, _ in record(env, FieldExpert(env, NOISELESS), seed=6, steps=25):  # another history first
        replay.sp = sp
        used.act(obs)
    fresh = FieldExpert(replay, NOISELESS)
    fresh.reset(np.random.default_rng(2))
    for obs, sp, action in reversed(rows):
        replay.sp = sp
        np.testing.assert_array_equal(used.act(obs), action)
        np.testing.assert_array_equal(fresh.act(obs), action)
    assert set(vars(used)) == {"env", "c", "shape", "rng"}   # nothing else carried between steps
    env.close()


@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_field_expert_succeeds_within_the_episode(shape):
    env = PegInHoleEnv(shape)
    expert = FieldExpert(env, CFG.demos)
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        expert.reset(np.random.default_rng(seed))
        for t in range(CFG.env.episode_steps):
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            if terminated or truncated:
                break
        assert info["success"] and t + 1 < CFG.env.episode_steps, (shape, seed)
    env.close()


@pytest.mark.parametrize("shape", ["hexagon", "square", "triangle"])
def test_field_expert_lifts_off_the_rim_when_misaligned_and_then_inserts(shape):
    """The own prior's failure state (P2): the peg on the rim over the hole, 0.27 rad off its fit. The expert
    lifts (stiff yaw, up to approach height), turns and inserts, where it used to search on the rim."""
    env, c = PegInHoleEnv(shape), CFG.demos
    expert = FieldExpert(env, c)
    for seed in range(2):
        env.reset(seed=seed)
        env.sim.reset(env.sim.hole_pos + [0.0, 0.0, 0.001], 0.27)
        obs = env._obs()
        assert field_mode(obs, shape, c) == "lift"
        action = field_action_of(expert, obs)
        assert action[2] > 0 and action[7] > 0.5            # up, stiff yaw
        expert.reset(np.random.default_rng(seed))
        for t in range(CFG.env.episode_steps):
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            if terminated or truncated:
                break
        assert info["success"], (shape, seed)
    env.close()


def field_action_of(expert, obs):
    """The field expert's noiseless action at obs (its env's setpoint)."""
    env = expert.env
    return field_action(obs, env.setpoint(), expert.shape, expert.c, env.cfg, env.stiffness_action)


def test_spiral_field_steps_along_an_archimedean_spiral_and_returns_beyond_its_radius():
    """From the estimate the setpoint walks the spiral of the spiral expert, r = pitch theta / 2 pi, an arc of
    about spiral_step per action once r > pitch, with no angle kept: it is read off the setpoint."""
    c, offset, theta = CFG.demos, np.zeros(2), 0.0
    while theta < 4 * math.pi:               # two turns from the estimate
        r = np.linalg.norm(offset)
        nxt = spiral_field(offset, c.spiral_pitch, c.spiral_step, c.search_radius)
        assert np.linalg.norm(nxt - offset) <= 1.05 * c.spiral_step
        if r > c.spiral_pitch:
            assert np.linalg.norm(nxt - offset) == pytest.approx(c.spiral_step, rel=0.05)
        theta += c.spiral_step / max(r, c.spiral_pitch)
        offset = nxt
        assert np.linalg.norm(offset) == pytest.approx(c.spiral_pitch * theta / (2 * math.pi), rel=1e-9)
        assert math.atan2(offset[1], offset[0]) == pytest.approx(math.remainder(theta, 2 * math.pi), abs=1e-9)
    far = np.array([c.search_radius * 1.01, 0.0])
    np.testing.assert_array_equal(spiral_field(far, c.spiral_pitch, c.spiral_step, c.search_radius), [0, 0])


def test_the_expert_is_selected_by_demos_expert_and_an_unknown_one_is_refused():
    env = PegInHoleEnv("circle")
    assert isinstance(domain.make_expert(env, CFG.demos), FieldExpert)          # the default
    assert isinstance(domain.make_expert(env, SPIRAL), ScriptedExpert)
    spiral_probe = config.load(overrides=["demos.probe=spiral"]).demos
    assert isinstance(domain.make_expert(env, spiral_probe, probe=True), ScriptedExpert)  # demos.probe picks it
    assert config.load("v1").demos.expert == config.load("v2").demos.expert == "spiral"
    with pytest.raises(config.ConfigError, match=r"demos.expert: must be one of \['field', 'spiral'\]"):
        config.load(overrides=["demos.expert=magic"])
    with pytest.raises(ValueError, match="estimate_error"):                    # v1's private error: spiral only
        FieldExpert(env, config.load(overrides=["demos.estimate_error=0.005"]).demos)
    env.close()
