"""The sweep probe (mprrl/domains/peg/probe.py): a policy shared by all shapes, so the dynamics discriminator's
probe episodes differ only through the contact dynamics; v1 and v2 keep the spiral probe.

How well its episodes tell the shapes apart is measured by stage 03 (metrics.csv), not here.
"""
import numpy as np
import pytest

from mprrl import config
from mprrl.domains.peg import domain, shapes
from mprrl.domains.peg.env import FORCE_Z, PegInHoleEnv
from mprrl.domains.peg.expert import ScriptedExpert
from mprrl.domains.peg.probe import SweepProbe, triangle_wave

CFG = config.load()
CONTACT = CFG.discriminator.contact_threshold


class ObservationOnly:
    """What the probe may read of an env: its settings, setpoint and stiffness map; no shape, no sim."""

    def __init__(self, env):
        self.cfg, self.setpoint, self.stiffness_action = env.cfg, env.setpoint, env.stiffness_action


def rollout(shape, seed, steps):
    """(actions, f_z of each next observation) of the sweep probe's first `steps` actions in shape's env,
    acting through the ObservationOnly stand-in (it fails if the probe reads the shape or the sim)."""
    env = PegInHoleEnv(shape)
    probe = SweepProbe(ObservationOnly(env), CFG.demos)
    obs, _ = env.reset(seed=seed)
    probe.reset(np.random.default_rng([seed, 1]))
    actions, forces = [], []
    for _ in range(steps):
        actions.append(probe.act(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        forces.append(float(obs[FORCE_Z]))
        if terminated or truncated:
            break
    env.close()
    return np.array(actions), np.array(forces)


def test_the_default_probe_is_the_sweep_and_v1_v2_pin_the_spiral():
    env = PegInHoleEnv("square")
    assert isinstance(domain.make_expert(env, CFG.demos, probe=True), SweepProbe)
    for profile in ("v1", "v2"):
        demos = config.load(profile).demos
        assert demos.probe == "spiral"
        assert isinstance(domain.make_expert(env, demos, probe=True), ScriptedExpert)
    env.close()


def test_triangle_wave_sweeps_between_minus_one_and_one():
    s = np.linspace(0, 8, 801)
    w = np.array([triangle_wave(v) for v in s])
    assert w.max() == pytest.approx(1) and w.min() == pytest.approx(-1)
    assert triangle_wave(0) == 0 and triangle_wave(1) == 1 and triangle_wave(3) == -1
    assert np.abs(np.diff(w)).max() <= 0.01 + 1e-9   # one rate everywhere: no jumps


@pytest.mark.parametrize("seed", [3, 8, 21])
def test_same_seeds_same_actions_in_every_shape_until_contact(seed):
    """Same rng seed and reset seed: identical actions in circle's and triangle's envs for every step
    before either touches (their states are then equal), and the probe reaches contact."""
    (a_circle, f_circle), (a_triangle, f_triangle) = (rollout(s, seed, 60) for s in ("circle", "triangle"))
    touched = (np.abs(f_circle) > CONTACT) | (np.abs(f_triangle[:len(f_circle)]) > CONTACT)
    assert touched.any(), "the probe never pressed on the rim"
    first = int(np.argmax(touched))
    assert first >= 5   # it approaches in free space first
    np.testing.assert_allclose(a_circle[:first + 1], a_triangle[:first + 1], atol=1e-5)


def test_the_sweep_turns_the_yaw_setpoint_both_ways_within_its_amplitude():
    env = PegInHoleEnv("circle")
    probe = SweepProbe(env, CFG.demos)
    obs, _ = env.reset(seed=5)
    probe.reset(np.random.default_rng(5))
    yaws = []
    for _ in range(80):
        obs, _, terminated, truncated, _ = env.step(probe.act(obs))
        yaws.append(env.setpoint()[1])
        if terminated or truncated:
            break
    env.close()
    turns = np.sign(np.diff(yaws))
    assert (turns > 0).any() and (turns < 0).any()
    noise = 3 * CFG.demos.action_noise * CFG.env.max_step_yaw * np.sqrt(len(yaws))   # the random walk of the noise
    assert np.ptp(yaws) <= 2 * CFG.demos.probe_sweep_amplitude + noise


@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_probe_actions_are_valid_in_every_shape(shape):
    actions, _ = rollout(shape, 2, 30)
    assert actions.dtype == np.float32 and actions.shape[1] == 8 and np.all(np.abs(actions) <= 1)
