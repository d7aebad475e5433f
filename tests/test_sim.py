"""The simulation is physically honest and stable, and the controller computes the law it claims.

Physics facts tested here: a misaligned peg does not enter even when pressed hard; the clearance in
the simulation is the one in params.yaml; random actions at both ends of the stiffness range never
give NaN, joint speeds or torques beyond the Panda's limits, or a peg outside the workspace.
"""
import math

import numpy as np
import pybullet as p
import pytest

from mprrl import config
from mprrl.domains.peg import shapes, sim
from mprrl.domains.peg.env import PegInHoleEnv
from mprrl.domains.peg.expert import ScriptedExpert, nearest_symmetric_yaw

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
    # the other symmetric angles the expert turns to from the +-90 deg initial range fit too
    ("hexagon", 60, True), ("square", 90, True), ("square", -90, True), ("triangle", 120, True),
    ("triangle", -120, True)])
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


@pytest.mark.parametrize("yaw_range", [math.pi / 3, math.pi / 2])
def test_every_needed_yaw_is_reachable_inside_the_joint_limits(envs, yaw_range):
    """At both ranges of the family card (+-60, +-90 deg), each initial yaw (IK reset) and each yaw an expert
    turns to (up to the triangle's +-120 deg) lies inside workspace_yaw and is reached with joint 7
    (~ -yaw with the 45 deg peg mount) well inside the Panda's limits."""
    c = CFG.env
    needed = max(abs(nearest_symmetric_yaw(sign * (yaw_range - 1e-3), shape))
                 for shape in shapes.SHAPES if shape != "circle" for sign in (1, -1))
    assert needed == pytest.approx(math.pi / 2 if yaw_range < math.pi / 2 else 2 * math.pi / 3, abs=1e-6)
    assert max(needed, yaw_range) + 0.1 < c.workspace_yaw  # + room for noise, never clamped
    s = envs["square"].sim
    for yaw in (-c.workspace_yaw, -needed, -yaw_range, yaw_range, needed, c.workspace_yaw):
        s.reset(s.hole_pos + [c.init_xy_radius, 0.0, c.init_height], yaw)
        q, _ = s.joint_state()
        assert sim.quat_yaw(s.tip_pose()[1]) == pytest.approx(yaw, abs=2e-3)
        assert np.all(q > s.q_low + 0.3) and np.all(q < s.q_high - 0.3), (yaw, q)


@pytest.mark.parametrize("profile, joint7", [("default", 0.0), ("v2", math.pi / 4)])
def test_the_peg_mount_sets_joint_7_of_the_aligned_peg(profile, joint7):
    """v3 turns the peg 45 deg in the hand so that yaw 0 sits at joint 7's centre (its range is symmetric);
    v1/v2's standard mount keeps joint 7 at 45 deg there, and its committed asset folders."""
    c = config.load(profile).env
    s = sim.PandaSim("square", c)
    try:
        s.reset(s.hole_pos + [0.0, 0.0, c.init_height], 0.0)
        q, _ = s.joint_state()
        assert q[6] == pytest.approx(joint7, abs=0.02)
        assert sim.quat_yaw(s.tip_pose()[1]) == pytest.approx(0.0, abs=2e-3)
        assert shapes.asset_dir("square", c).parent == shapes.ASSETS
    finally:
        s.close()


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
            tip = info["true_offset"]  # the box is around the true hole (the observation is to the estimate)
            assert np.all(tip >= lo) and np.all(tip <= hi)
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


def test_per_step_matrix_equals_the_torque_law(envs):
    """control_terms' A @ [q, qdot, 1, f, g] (the per-physics-step form) == impedance_torque with the
    pose error linear in q and f: e = e_from + f (e_to - e_from) - J (q - q0)."""
    rng = np.random.default_rng(1)
    s, q0, _ = _random_state(envs["circle"], rng)
    J, M = s.jacobian(q0), s.mass_matrix(q0)
    K = np.array([400.0, 1500.0, 800.0, 30.0, 30.0, 5.0])
    e_from, e_to = rng.normal(0, 0.01, 6), rng.normal(0, 0.01, 6)
    A, D = s.control_terms(K, q0, J, M, e_from, e_to)
    M_inv = np.linalg.inv(M)
    for f in (0.1, 0.5, 1.0):
        q, qdot, g = q0 + rng.normal(0, 0.01, 7), rng.normal(0, 0.3, 7), rng.normal(0, 1, 7)
        e = e_from + f * (e_to - e_from) - J @ (q - q0)
        tau, D_ref = sim.impedance_torque(J, M_inv, np.linalg.inv(J @ M_inv @ J.T), K, CFG.env.damping_ratio,
                                          e, J @ qdot, qdot, q, s.q_rest, CFG.env.stiffness_null, g)
        np.testing.assert_allclose(A @ np.concatenate([q, qdot, [1.0, f], g]), tau, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(D, D_ref, rtol=1e-9)


def test_damping_is_mass_scaled(envs):
    """D = 2 zeta sqrt(K Lambda): far below the unstable 2 sqrt(K) for the light wrist about z."""
    s = envs["square"].sim
    envs["square"].reset(seed=0)
    q, _ = s.joint_state()
    J, M = s.jacobian(q), s.mass_matrix(q)
    K = np.array([1000.0, 1000.0, 1000.0, 30.0, 30.0, 20.0])
    _, D = s.control_terms(K, q, J, M, np.zeros(6), np.zeros(6))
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


def test_setpoint_rotation_error_moves_linearly_within_a_control_step():
    """control_step interpolates the setpoint's error linearly from the old setpoint's to the target's:
    exact for the position; for the rotation vector within 1e-6 rad of the exact error to the
    interpolated yaw, for peg tilts up to 0.02 rad, yaw errors up to 0.5 rad and the largest yaw step."""
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        axis = rng.normal(size=2)
        tilt = p.getQuaternionFromAxisAngle([*(axis / np.linalg.norm(axis)), 0.0], rng.uniform(0, 0.02))
        quat = p.multiplyTransforms((0, 0, 0), tilt, (0, 0, 0), sim.yaw_quat(rng.uniform(-1.5, 1.5)))[1]
        yaw0, dyaw = sim.quat_yaw(quat) + rng.uniform(-0.5, 0.5), CFG.env.max_step_yaw * rng.choice([-1, 1])
        e0, e1 = (sim.pose_error(np.zeros(3), y, np.zeros(3), quat) for y in (yaw0, yaw0 + dyaw))
        for f in np.linspace(0, 1, 11):
            exact = sim.orientation_error(sim.yaw_quat(yaw0 + f * dyaw), quat)
            worst = max(worst, np.abs(e0[3:] + f * (e1[3:] - e0[3:]) - exact).max())
    assert worst < 1e-6, worst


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


# ---- the controller against the per-physics-step computation it replaced ----
# Until issue 9 every physics step read the tip pose by forward kinematics and computed the exact
# pose error to the interpolated setpoint (J and M were held for the control step, as now). That
# computation is kept here, written with impedance_torque and the general orientation_error, to bound
# what the once-per-control-step linearisation (mprrl/domains/peg/sim.py: control_terms) changes.
def _clamped(s, target_pos, target_yaw):
    w = CFG.env.workspace_yaw
    return np.clip(target_pos, s.ws_low, s.ws_high), min(max(float(target_yaw), -w), w)


def reference_torque(s, J, M, K, set_pos, set_yaw):
    """The clipped torque of the law in the current state: fresh q, qdot, tip pose and g(q, qdot)."""
    states = p.getJointStates(s.robot, s.joints, physicsClientId=s.client)
    q, qdot = np.array([x[0] for x in states]), np.array([x[1] for x in states])
    link = p.getLinkState(s.robot, s.tip_link, computeForwardKinematics=1, physicsClientId=s.client)
    e = np.concatenate([set_pos - np.array(link[4]), sim.orientation_error(sim.yaw_quat(set_yaw), link[5])])
    g = np.array(p.calculateInverseDynamics(s.robot, q.tolist(), qdot.tolist(), [0.0] * 7,
                                            physicsClientId=s.client))
    M_inv = np.linalg.inv(M)
    tau, _ = sim.impedance_torque(J, M_inv, np.linalg.inv(J @ M_inv @ J.T), K, CFG.env.damping_ratio, e, J @ qdot,
                                  qdot, q, s.q_rest, CFG.env.stiffness_null, g)
    return np.clip(tau, -sim.TORQUE_LIMIT, sim.TORQUE_LIMIT)


def reference_control_step(s, target_pos, target_yaw, k_trans, k_yaw, n_steps):
    """PandaSim.control_step as it was before issue 9: the reference law every physics step."""
    target_pos, target_yaw = _clamped(s, target_pos, target_yaw)
    K = np.array([*k_trans, s.k_rot_xy, s.k_rot_xy, k_yaw], dtype=float)
    q0, _ = s.joint_state()
    J, M = s.jacobian(q0), s.mass_matrix(q0)
    wrist = np.zeros(3)
    for i in range(1, n_steps + 1):
        f = i / n_steps
        tau = reference_torque(s, J, M, K, s.setpoint + f * (target_pos - s.setpoint),
                               s.setpoint_yaw + f * (target_yaw - s.setpoint_yaw))
        p.setJointMotorControlArray(s.robot, s.joints, p.TORQUE_CONTROL, forces=tau.tolist(),
                                    physicsClientId=s.client)
        p.stepSimulation(physicsClientId=s.client)
        wrist += p.getJointState(s.robot, s.peg_link, physicsClientId=s.client)[2][:3]
    s.last_tau = tau
    s.setpoint, s.setpoint_yaw = target_pos, target_yaw
    return s.external_force_z(wrist / n_steps, s.tip_pose()[1])


def _expert_episode(env, seed, actions=None):
    """(actions, tip positions, force readings, success) of the expert's episode, or of replaying
    `actions` open loop from the same reset."""
    expert = ScriptedExpert(env, CFG.demos)
    obs, _ = env.reset(seed=seed)
    expert.reset(np.random.default_rng(seed))
    taken, tips, forces, done = [], [], [], False
    while not done:
        a = expert.act(obs) if actions is None else actions[len(taken)]
        obs, _, terminated, truncated, info = env.step(a)
        taken.append(a)
        tips.append(env.sim.tip_pose()[0])
        forces.append(info["contact_force_z"])
        done = terminated or truncated or (actions is not None and len(taken) == len(actions))
    return np.array(taken), np.array(tips), np.array(forces), info["success"]


def test_applied_torque_matches_the_per_step_law(envs, monkeypatch):
    """In every physics step of expert episodes (approach, search on the rim, insertion) the torque
    control_step applies differs from the reference law in the same state by < 0.03 Nm on every joint
    (measured: at most 0.012 Nm, 99% below 0.004 Nm, against up to 28 Nm on joint 2)."""
    step = {}
    apply = p.setJointMotorControlArray

    def checked_apply(body, joints, mode, forces, physicsClientId):
        s, i = step["sim"], step["i"] + 1
        f = i / step["n"]
        (sp, sp_yaw), (tp, t_yaw) = step["start"], step["end"]
        ref = reference_torque(s, step["J"], step["M"], step["K"], sp + f * (tp - sp),
                               sp_yaw + f * (t_yaw - sp_yaw))
        step["diff"] = np.maximum(step["diff"], np.abs(np.array(forces) - ref))
        step["i"] = i
        return apply(body, joints, mode, forces=forces, physicsClientId=physicsClientId)

    monkeypatch.setattr(sim.p, "setJointMotorControlArray", checked_apply)
    for shape, env in envs.items():
        s = env.sim
        step["diff"] = np.zeros(7)

        def control_step(target_pos, target_yaw, k_trans, k_yaw, n_steps, s=s, real=s.control_step):
            q0, _ = s.joint_state()
            step.update(sim=s, i=0, n=n_steps, J=s.jacobian(q0), M=s.mass_matrix(q0),
                        K=np.array([*k_trans, s.k_rot_xy, s.k_rot_xy, k_yaw], dtype=float),
                        start=(s.setpoint.copy(), s.setpoint_yaw), end=_clamped(s, target_pos, target_yaw))
            return real(target_pos, target_yaw, k_trans, k_yaw, n_steps)

        monkeypatch.setattr(s, "control_step", control_step)
        for seed in range(2):
            _expert_episode(env, seed)
        assert step["diff"].max() < 0.03, (shape, step["diff"])


@pytest.mark.parametrize("shape", shapes.SHAPES)
def test_trajectories_match_the_per_step_law(envs, monkeypatch, shape):
    """Expert episodes replayed open loop with the reference controller: the same success and the tip
    within 0.1 mm (median over the episode; measured 0.001-0.06 mm). Sliding and catching contacts
    amplify any difference: a 0.1% stiffness change of the reference itself moves the tip by up to
    3 mm in these episodes, so the largest deviation is bounded by twice that sensitivity (or 0.1 mm), or
    by the reference's largest tip move in one control step: the peg's drop off the rim into the hole is a
    threshold event whose moment may shift within a step (at +-90 deg, square and triangle seed 1: 3.8 and
    1.8 mm at the drop, against a 0.1% sensitivity of 0.2 mm and 7 um, and a 4.3 mm step move)."""
    env = envs[shape]
    s = env.sim
    for seed in range(3):
        actions, tips, _, success = _expert_episode(env, seed)
        monkeypatch.setattr(s, "control_step", lambda *a: reference_control_step(s, *a))
        _, ref_tips, _, ref_success = _expert_episode(env, seed, actions)
        monkeypatch.setattr(s, "control_step", lambda t, y, k, ky, n: reference_control_step(
            s, t, y, np.asarray(k) * 1.001, ky, n))
        _, stiffer_tips, _, _ = _expert_episode(env, seed, actions)
        monkeypatch.undo()
        deviation = np.linalg.norm(tips - ref_tips, axis=1)
        sensitivity = np.linalg.norm(stiffer_tips - ref_tips, axis=1)
        assert success and ref_success, (seed, success, ref_success)
        assert np.median(deviation) < 1e-4, (seed, np.median(deviation))
        step_move = np.linalg.norm(np.diff(ref_tips, axis=0), axis=1).max()
        assert deviation.max() <= max(1e-4, 2 * sensitivity.max(), step_move), (seed, deviation.max(), step_move)


def test_controller_is_deterministic_in_contact(envs):
    """The same commands from the same reset give the same torques, poses and forces, bit for bit."""
    s = envs["hexagon"].sim

    def press_and_slide():
        s.reset(s.hole_pos + [0.007, 0.0, 0.002], 0.0)
        out = []
        for i in range(20):
            force = s.control_step(s.hole_pos + [0.007 - 0.0005 * i, 0.0, -0.02], 0.01 * i, [600.0, 600.0, 800.0],
                                   10.0, 10)
            out.append(np.concatenate([s.last_tau, s.tip_pose()[0], s.joint_state()[1], [force]]))
        return np.array(out)

    first = press_and_slide()
    assert first[:, -1].max() > 5.0                  # it was pressed on the rim
    assert np.array_equal(first, press_and_slide())
