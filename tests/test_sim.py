"""The simulation is physically honest and stable, and the controller computes the law it claims.

Physics facts tested here: a misaligned peg does not enter even when pressed hard; the clearance in
the simulation is the one in params.yaml; random actions at both ends of the stiffness range never
give NaN, joint speeds or torques beyond the Panda's limits, or a peg outside the workspace.
"""
import math

import numpy as np
import pybullet as p
import pytest

from common import config, shapes, sim
from common.env import PegInHoleEnv
from common.expert import nearest_symmetric_yaw

CFG = config.load()
PRESS = np.array([0, 0, -1, 0, 1, 1, 1, 1], np.float32)    # push down, maximum stiffness


@pytest.fixture(scope="module")
def envs():
    made = {s: PegInHoleEnv(s) for s in shapes.SHAPES}
    yield made
    for e in made.values():
        e.close()


# ---- physical honesty ----
@pytest.mark.parametrize("shape, yaw_deg, enters", [
    ("square", 45, False), ("hexagon", 30, False), ("triangle", 60, False),
    ("square", 60, False),                            # the hexagon's alignment does not fit the square
    ("square", 0, True), ("hexagon", 0, True), ("triangle", 0, True), ("circle", 0, True),
    # the other symmetric angles the expert turns to from the +-60 deg initial range fit too
    ("hexagon", 60, True), ("square", 90, True), ("square", -90, True)])
def test_misaligned_peg_stays_out_aligned_goes_in(envs, shape, yaw_deg, enters):
    env = envs[shape]
    env.reset(seed=0)
    env.sim.reset(env.sim.hole_pos + [0.0, 0.0, 0.005], math.radians(yaw_deg))
    steps_3s = round(3.0 * CFG.env.physics_hz / CFG.env.action_repeat)
    depths, successes = [], []
    for _ in range(steps_3s):
        _, _, terminated, _, info = env.step(PRESS)
        depths.append(info["insertion_depth"])
        successes.append(info["success"])
        if terminated:
            break
    if enters:
        assert successes[-1] and max(depths) >= CFG.env.success_depth
    else:
        assert max(depths) < 0.005 and not any(successes)
        assert info["contact_force_z"] > 20.0       # it really was pressed against the rim


def test_clearance_measured_by_contact_matches_params(envs):
    """Push the aligned peg sideways inside the hole; it stops at the clearance (flats face +x)."""
    c = CFG.env.clearance
    for shape, env in envs.items():
        sim_ = env.sim
        for sign in (1, -1):
            env.reset(seed=0)
            sim_.reset(sim_.hole_pos + [0.0, 0.0, -0.01], 0.0)
            for _ in range(24):
                sim_.control_step(sim_.hole_pos + [sign * 0.005, 0, -0.01], 0.0, [300.0] * 3, 30.0, 10)
            travel = sign * (sim_.tip_pose()[0] - sim_.hole_pos)[0]
            # the triangle's -x side is a corner of the peg in a corner of the hole: 2 c away
            expected = 2 * c if (shape == "triangle" and sign < 0) else c
            assert abs(travel - expected) < 0.0002, (shape, sign, travel)


def test_clearance_measured_by_closest_points_matches_params(envs):
    """Centred and aligned in the hole, the peg's closest distance to the walls is the clearance."""
    for shape, env in envs.items():
        s = env.sim
        env.reset(seed=0)
        s.reset(s.hole_pos + [0.0, 0.0, -0.01], 0.0)
        pts = p.getClosestPoints(s.robot, s.hole, 0.01, s.peg_link, -1, physicsClientId=s.client)
        gap = min(pt[8] for pt in pts)
        assert abs(gap - CFG.env.clearance) < 0.0002, (shape, gap)


def test_pybullet_margins_are_what_shapes_assumes():
    """Boxes and implicit cylinders are exact; a convex mesh is inflated by shapes.MARGIN."""
    cid = p.connect(p.DIRECT)
    try:
        box = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05] * 3, physicsClientId=cid),
                                physicsClientId=cid)
        verts = shapes.polygon(4, 0.01)
        mesh_v = [[x, y, z] for z in (-0.02, 0.02) for x, y in verts]
        mesh = p.createMultiBody(1, p.createCollisionShape(p.GEOM_MESH, vertices=mesh_v, physicsClientId=cid),
                                 basePosition=[0.05 + 0.01 + 0.003, 0, 0], physicsClientId=cid)
        gap_mesh = min(x[8] for x in p.getClosestPoints(box, mesh, 0.02, physicsClientId=cid))
        assert abs(gap_mesh - (0.003 - shapes.MARGIN)) < 1e-5
    finally:
        p.disconnect(cid)


def test_every_needed_yaw_is_reachable_inside_the_joint_limits(envs):
    """Each initial yaw (IK reset) and each yaw an expert turns to (up to the square's +-90 deg) lies
    inside workspace_yaw and is reached with joint 7 (~0.785 - yaw) well inside the Panda's limits."""
    c = CFG.env
    needed = max(abs(nearest_symmetric_yaw(sign * c.init_yaw_range, shape))
                 for shape in shapes.SHAPES if shape != "circle" for sign in (1, -1))
    assert needed == pytest.approx(math.pi / 2, abs=1e-6)      # the square at the range's ends
    assert max(needed, c.init_yaw_range) + 0.1 < c.workspace_yaw  # + room for noise, never clamped
    s = envs["square"].sim
    for yaw in (-c.workspace_yaw, -math.pi / 2, -c.init_yaw_range, c.init_yaw_range, math.pi / 2, c.workspace_yaw):
        s.reset(s.hole_pos + [c.init_xy_radius, 0.0, c.init_height], yaw)
        q, _ = s.joint_state()
        assert sim.quat_yaw(s.tip_pose()[1]) == pytest.approx(yaw, abs=2e-3)
        assert np.all(q > s.q_low + 0.3) and np.all(q < s.q_high - 0.3), (yaw, q)


# ---- stability ----
@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_random_actions_stable_at_both_stiffness_ends(shape):
    """2,500 random actions per shape (10,000 in all), half at the lowest and half at the highest
    stiffness, without resets: no NaN, speeds and torques within the Panda's limits, peg in the box."""
    env = PegInHoleEnv(shape, episode_steps=10000)
    tol = 0.002      # the box clamps the setpoint; the tip may lag it by its compliance
    rng = np.random.default_rng(7)
    env.reset(seed=7)
    lo = env.sim.ws_low - env.sim.hole_pos - tol
    hi = env.sim.ws_high - env.sim.hole_pos + tol
    for stiffness in (-1.0, 1.0):
        for _ in range(1250):
            a = rng.uniform(-1, 1, 8)
            a[4:] = stiffness
            obs, reward, terminated, _, info = env.step(a.astype(np.float32))
            assert np.all(np.isfinite(obs)) and math.isfinite(reward)
            assert np.all(np.abs(obs[7:14]) < sim.SPEED_LIMIT)
            assert np.all(np.abs(env.sim.last_tau) <= sim.TORQUE_LIMIT + 1e-9)
            assert np.all(obs[14:17] >= lo) and np.all(obs[14:17] <= hi)
            if terminated:
                env.reset(seed=int(rng.integers(1 << 30)))
    env.close()


# ---- the controller ----
def _random_state(env, rng):
    env.reset(seed=int(rng.integers(1000)))
    s = env.sim
    q, _ = s.joint_state()
    q = q + rng.normal(0, 0.05, 7)
    qdot = rng.normal(0, 0.3, 7)
    return s, q, qdot


def test_jacobian_matches_finite_differences(envs):
    s = envs["square"].sim
    envs["square"].reset(seed=1)
    q, _ = s.joint_state()
    J = s.jacobian(q)
    eps = 1e-4       # PyBullet poses are float32: smaller steps drown in rounding
    num = np.zeros((6, 7))
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        s.set_joints(q + dq)
        p1, q1 = s.tip_pose()
        s.set_joints(q - dq)
        p0, q0 = s.tip_pose()
        num[:3, i] = (p1 - p0) / (2 * eps)
        num[3:, i] = sim.orientation_error(q1, q0) / (2 * eps)
    s.set_joints(q)
    assert np.abs(num - J).max() < 2e-3


def test_torque_law_against_independent_computation(envs):
    """impedance_torque == the operational-space law written out independently here."""
    rng = np.random.default_rng(0)
    s, q, qdot = _random_state(envs["hexagon"], rng)
    J, M = s.jacobian(q), s.mass_matrix(q)
    M_inv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ M_inv @ J.T)
    K = np.array([700.0, 900.0, 1200.0, 30.0, 30.0, 12.0])
    e, xdot = rng.normal(0, 0.01, 6), J @ qdot
    g = rng.normal(0, 1, 7)
    zeta, k_null = 0.7, 10.0
    tau, D = sim.impedance_torque(J, M_inv, Lam, K, zeta, e, xdot, qdot, q, s.q_rest, k_null, g)
    # independent: solve instead of inverse, explicit loops for the diagonals, N = I - Jbar J
    Lam2 = np.linalg.solve(J @ np.linalg.solve(M, J.T), np.eye(6))
    D2 = np.array([2 * zeta * math.sqrt(K[i] * Lam2[i, i]) for i in range(6)])
    F = np.array([K[i] * e[i] - D2[i] * xdot[i] for i in range(6)])
    Jbar = np.linalg.solve(M, J.T) @ Lam2
    N = np.eye(7) - Jbar @ J
    tau_null = np.array([k_null * (s.q_rest[i] - q[i]) - 2 * math.sqrt(k_null * M[i, i]) * qdot[i]
                         for i in range(7)])
    tau2 = J.T @ F + N.T @ tau_null + g
    np.testing.assert_allclose(D, D2, rtol=1e-8)
    np.testing.assert_allclose(tau, tau2, rtol=1e-7, atol=1e-7)
    # the projector removes null-space torques from the task: J M^-1 N^T tau_null = 0
    np.testing.assert_allclose(J @ M_inv @ N.T @ tau_null, 0, atol=1e-6)


def test_fused_per_step_terms_equal_the_torque_law(envs):
    """control_terms' G @ [e, q, qdot] + c + g (the per-physics-step form) == impedance_torque."""
    rng = np.random.default_rng(1)
    s, q, qdot = _random_state(envs["circle"], rng)
    J, M = s.jacobian(q), s.mass_matrix(q)
    K = np.array([400.0, 1500.0, 800.0, 30.0, 30.0, 5.0])
    G, c, D = s.control_terms(K, q, J, M)
    e, g = rng.normal(0, 0.01, 6), rng.normal(0, 1, 7)
    M_inv = np.linalg.inv(M)
    tau, D_ref = sim.impedance_torque(J, M_inv, np.linalg.inv(J @ M_inv @ J.T), K, CFG.env.damping_ratio,
                                      e, J @ qdot, qdot, q, s.q_rest, CFG.env.stiffness_null, g)
    np.testing.assert_allclose(G @ np.concatenate([e, q, qdot]) + c + g, tau, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(D, D_ref)


def test_damping_is_mass_scaled(envs):
    """D = 2 zeta sqrt(K Lambda): far below the unstable 2 sqrt(K) for the light wrist about z."""
    s = envs["square"].sim
    envs["square"].reset(seed=0)
    q, _ = s.joint_state()
    J, M = s.jacobian(q), s.mass_matrix(q)
    K = np.array([1000.0, 1000.0, 1000.0, 30.0, 30.0, 20.0])
    _, _, D = s.control_terms(K, q, J, M)
    Lam = np.linalg.inv(J @ np.linalg.inv(M) @ J.T)
    np.testing.assert_allclose(D, 2 * CFG.env.damping_ratio * np.sqrt(K * np.diag(Lam)))
    assert Lam[5, 5] < 0.05                      # the effective rotational inertia about z is tiny
    assert D[5] < 0.3 * 2 * math.sqrt(K[5])     # so unscaled damping would be far too strong


def test_torques_are_clipped_to_the_panda_limits(envs):
    """A large yaw jump at the stiffest yaw gain demands more than joint 7's 12 Nm: it is clipped."""
    env = envs["square"]
    env.reset(seed=0)
    s = env.sim
    hi_k = CFG.env.stiffness_yaw[1]
    s.control_step(s.setpoint, s.setpoint_yaw + 1.0, [1500.0] * 3, hi_k, 1)
    assert np.all(np.abs(s.last_tau) <= sim.TORQUE_LIMIT)
    assert np.isclose(abs(s.last_tau[6]), sim.TORQUE_LIMIT[6])


def test_setpoint_clamped_to_workspace(envs):
    env = envs["triangle"]
    env.reset(seed=0)
    s = env.sim
    s.control_step(s.hole_pos + [1.0, -1.0, 1.0], 5.0, [800.0] * 3, 15.0, 1)
    np.testing.assert_allclose(s.setpoint, [s.ws_high[0], s.ws_low[1], s.ws_high[2]])
    assert s.setpoint_yaw == CFG.env.workspace_yaw


def test_fast_orientation_error_matches_general_one():
    cid = p.connect(p.DIRECT)
    try:
        rng = np.random.default_rng(3)
        for _ in range(20):
            yaw = rng.uniform(-3, 3)
            quat = p.getQuaternionFromEuler(rng.uniform(-3, 3, 3).tolist(), physicsClientId=cid)
            fast = sim._down_yaw_error(math.cos(yaw / 2), math.sin(yaw / 2), quat)
            np.testing.assert_allclose(fast, sim.orientation_error(sim.yaw_quat(yaw), quat), atol=1e-6)
        assert sim.quat_yaw(sim.yaw_quat(0.3)) == pytest.approx(0.3, abs=1e-6)
    finally:
        p.disconnect(cid)


def test_wrist_force_reading_matches_contact_forces(envs):
    """The observed force (wrist sensor, control-step mean) equals the contact normal forces at rest."""
    env = envs["square"]
    env.reset(seed=0)
    s = env.sim
    assert abs(s.control_step(s.setpoint, s.setpoint_yaw, [800.0] * 3, 15.0, 10)) < 0.05   # free space
    s.reset(s.hole_pos + [0.006, 0.0, 0.002], 0.0)        # over the rim, off the hole
    target = s.hole_pos + [0.006, 0.0, -0.02]             # 2 cm below the top face: ~16 N at 800 N/m
    for _ in range(30):
        force = s.control_step(target, 0.0, [800.0] * 3, 15.0, 10)
    assert force > 10.0
    assert force == pytest.approx(s.contact_force_z(), abs=0.3)
