"""PegInHoleEnv: gymnasium API, the shared observation/action/info interface, determinism."""
import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mprrl import config
from mprrl.domains.peg import shapes
from mprrl.domains.peg.env import ACT_DIM, OBS_DIM, OBS_SCALE, PegInHoleEnv

CFG = config.load()


@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_check_env_passes(shape):
    env = PegInHoleEnv(shape, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # the unbounded-Box and no-spec notices are not errors
        check_env(env)
    env.close()


def test_spaces_obs_info_and_scale():
    env = PegInHoleEnv("hexagon")
    assert env.observation_space.shape == (OBS_DIM,) == (19,)   # the default: no setpoint
    assert env.action_space.shape == (ACT_DIM,) == (8,)
    assert env.action_space.low.min() == -1 and env.action_space.high.max() == 1
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (19,)
    assert set(info) >= {"success", "insertion_depth", "contact_force_z"}
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(info["success"], bool) and isinstance(info["insertion_depth"], float)
    assert isinstance(reward, float) and reward < 0
    assert OBS_SCALE.shape == (19,) and OBS_SCALE.dtype == np.float32 and np.all(OBS_SCALE > 0)
    env.close()


def test_the_setpoint_is_observed_only_with_observe_setpoint():
    """observe_setpoint appends the setpoint minus the tip (x y z yaw) after f_z; else the 19-d observation."""
    with_sp = PegInHoleEnv("square", observe_setpoint=True)
    without = PegInHoleEnv("square", observe_setpoint=False)
    rng = np.random.default_rng(0)
    obs, _ = with_sp.reset(seed=5)
    old, _ = without.reset(seed=5)
    for _ in range(6):
        action = rng.uniform(-1, 1, 8).astype(np.float32)
        obs, old = with_sp.step(action)[0], without.step(action)[0]
        sp, sp_yaw = with_sp.setpoint()
        np.testing.assert_allclose(obs[19:22], sp - obs[14:17], atol=1e-6)
        assert obs[22] == pytest.approx(sp_yaw - obs[17], abs=1e-6)
        np.testing.assert_array_equal(obs[:19], old)   # the same physics, the same 19 entries
    assert old.shape == (19,) and without.observation_space.shape == (19,)
    assert with_sp.obs_scale.shape == (23,) and without.obs_scale.shape == (19,)
    with_sp.close()
    without.close()


def test_reset_samples_the_configured_initial_distribution():
    env = PegInHoleEnv("square")
    c = CFG.env
    offsets, yaws = [], []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        offsets.append(info["true_offset"])  # the initial state is drawn around the true hole
        yaws.append(obs[17])
        assert info["insertion_depth"] == pytest.approx(-c.init_height, abs=2e-4)
        assert np.all(obs[7:14] == 0)                      # starts at rest
    offsets, yaws = np.array(offsets), np.array(yaws)
    assert np.all(np.linalg.norm(offsets[:, :2], axis=1) <= c.init_xy_radius + 2e-4)
    assert np.all(np.abs(yaws) <= c.init_yaw_range + 2e-3)
    assert np.unique(offsets[:, 0]).size == 12           # different seeds, different starts
    env.close()


def _trajectory(env, seed, steps=40):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, reward, _, _, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        out.append(obs)
        rewards.append(reward)
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize("shape", ["circle", "triangle"])
def test_same_seed_same_trajectory_bit_for_bit(shape):
    env = PegInHoleEnv(shape)
    first = _trajectory(env, 5)
    other = _trajectory(env, 6)                 # a different episode in between
    again = _trajectory(env, 5)
    fresh_env = PegInHoleEnv(shape)
    fresh = _trajectory(fresh_env, 5)           # and a fresh simulator
    for a, b in [(first, again), (first, fresh)]:
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(first[0], other[0])
    env.close()
    fresh_env.close()


def test_truncation_after_episode_steps_and_reward_is_minus_distance():
    env = PegInHoleEnv("circle", episode_steps=5)
    env.reset(seed=0)
    for t in range(5):
        obs, reward, terminated, truncated, info = env.step(np.zeros(8, np.float32))
        assert truncated == (t == 4) and not terminated
    tip = obs[14:17].astype(np.float64)
    goal = np.array([0.0, 0.0, -CFG.env.success_depth])
    assert reward == pytest.approx(-CFG.env.reward_dist_scale * np.linalg.norm(tip - goal), rel=1e-4)
    env.close()


def test_success_terminates_with_bonus():
    env = PegInHoleEnv("square")
    env.reset(seed=0)
    env.sim.reset(env.sim.hole_pos + [0.0, 0.0, 0.002], 0.0)
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(np.array([0, 0, -1, 0, 0, 0, 0, 0], np.float32))
        if terminated:
            break
    assert terminated and info["success"] and not truncated
    assert info["insertion_depth"] >= CFG.env.success_depth
    assert reward > CFG.env.success_bonus - 1.0
    env.close()


def test_action_moves_setpoint_by_max_step_and_maps_stiffness():
    env = PegInHoleEnv("hexagon")
    env.reset(seed=1)
    sp0, yaw0 = env.setpoint()
    env.step(np.array([1, -0.5, 0.25, -1, -1, 1, 0, 1], np.float32))
    sp1, yaw1 = env.setpoint()
    np.testing.assert_allclose(sp1 - sp0, np.array([1, -0.5, 0.25]) * CFG.env.max_step_xyz, atol=1e-12)
    assert yaw1 - yaw0 == pytest.approx(-CFG.env.max_step_yaw)
    k, k_yaw = env.stiffness(np.array([0, 0, 0, 0, -1, 1, 0, 1.0]))
    lo, hi = CFG.env.stiffness_trans
    np.testing.assert_allclose(k, [lo, hi, (lo + hi) / 2])
    assert k_yaw == CFG.env.stiffness_yaw[1]
    back = env.stiffness_action(k, k_yaw)
    np.testing.assert_allclose(back, [-1, 1, 0, 1], atol=1e-12)
    env.close()


def test_overrides_apply_and_bad_ones_fail():
    env = PegInHoleEnv("square", episode_steps=7, friction=0.5)   # (a geometry override would write new assets)
    assert env.cfg.episode_steps == 7 and env.cfg.friction == 0.5
    env.close()
    with pytest.raises(config.ConfigError, match="env.clearance"):
        PegInHoleEnv("square", clearance=-1.0)
    with pytest.raises(config.ConfigError, match="unknown key"):
        PegInHoleEnv("square", no_such_key=1)
    with pytest.raises(ValueError, match="unknown shape"):
        PegInHoleEnv("pentagon")


def test_render_is_an_rgb_image_of_the_scene():
    env = PegInHoleEnv("triangle", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 10                      # not a blank frame
    env.close()


def test_yaw_offset_is_wrapped_and_symmetry_table():
    env = PegInHoleEnv("triangle")
    env.reset(seed=0)
    env.sim.reset(env.sim.hole_pos + [0.0, 0.0, 0.03], 1.1)
    _, yaw = env.tip()
    assert yaw == pytest.approx(1.1, abs=1e-3) and -math.pi <= yaw < math.pi
    assert shapes.SYMMETRY["square"] == pytest.approx(math.pi / 2)
    env.close()


def test_information_parity_the_hole_is_seen_only_through_an_estimate():
    """Observation offset = tip - estimated rim centre, the estimate within hole_estimate_error of the
    true centre (xy only), reward to the estimated goal, success by the true depth (SPEC section 9)."""
    env = PegInHoleEnv("square")
    errors = []
    for seed in range(40):
        obs, info = env.reset(seed=seed)
        error = env.hole_estimate - env.sim.hole_pos
        errors.append(np.linalg.norm(error[:2]))
        assert error[2] == 0.0
        tip = env.sim.tip_pose()[0]
        np.testing.assert_allclose(obs[14:17], tip - env.hole_estimate, atol=1e-6)
        np.testing.assert_allclose(info["true_offset"], tip - env.sim.hole_pos, atol=1e-12)
    assert max(errors) <= CFG.env.hole_estimate_error + 1e-12
    assert max(errors) > 0.5 * CFG.env.hole_estimate_error  # drawn over the disc, not a point
    obs, reward, terminated, _, info = env.step(np.zeros(8, np.float32))
    goal = env.hole_estimate - [0.0, 0.0, CFG.env.success_depth]
    assert reward == pytest.approx(-CFG.env.reward_dist_scale * np.linalg.norm(env.sim.tip_pose()[0] - goal))
    assert info["insertion_depth"] == pytest.approx(env.sim.hole_pos[2] - env.sim.tip_pose()[0][2])
    env.close()


def test_zero_estimate_error_is_the_exact_hole_of_v1():
    env = PegInHoleEnv("hexagon", hole_estimate_error=0.0)
    obs, info = env.reset(seed=5)
    np.testing.assert_array_equal(env.hole_estimate, env.sim.hole_pos)
    np.testing.assert_allclose(obs[14:17], info["true_offset"], atol=1e-6)
    env.close()
