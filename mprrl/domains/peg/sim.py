"""The simulated Panda holding a peg above a hole, and its variable-impedance torque controller.

PyBullet in `p.DIRECT` mode, one client per `PandaSim`. The peg is a fixed link of the robot
(mprrl/domains/peg/shapes.py), so there is no constraint to slip. Every physics step applies

    tau = J^T F + N^T tau_null + g(q, qdot),   F = K e - D xdot,     tau clipped to the Panda's limits

with e the position and orientation error of the peg tip to the equilibrium pose (setpoint),
D_i = 2 zeta sqrt(K_i Lambda_ii) (damping scaled by the effective mass Lambda = (J M^-1 J^T)^-1;
the plain 2 sqrt(K) diverges at 240 Hz because the wrist's inertia about z is tiny), a joint-space
spring-damper to a rest posture projected into the null space of the task (dynamically consistent
projector N = I - Jbar J, Jbar = M^-1 J^T Lambda), and g the gravity and Coriolis torques from
`calculateInverseDynamics(q, qdot, 0)`.

What changes slowly is computed once per control step (1/24 s by default) rather than per physics
step: J, M, Lambda, D, the null-space projector and the tip pose. Within the step the tip's pose
error is taken linear in q, e(q) = e(q0) - J (q - q0) (an O(|q - q0|^2) error), and the setpoint's
error moves linearly from the old setpoint's to the target's (exact for the position; within 1e-6
rad for the rotation vector at the largest yaw step); all of it is folded into one (7, 23) matrix A,
tau = A [q, qdot, 1, f, g], f = i / n_steps. tests/test_sim.py bounds what this changes against the
exact per-physics-step computation (forward kinematics and exact error every step): < 0.03 Nm per
joint, measured at most 0.012 Nm. Every physics step reads q, qdot and the wrist sensor in one call
and computes g(q, qdot) fresh; the tip velocity is J qdot with the control step's J. The setpoint
moves linearly within a control step (so its speed is bounded by max_step / control period: PyBullet
does not enforce joint speed limits under torque control) and is clamped to the workspace box
around the hole.
"""
import math

import numpy as np

from mprrl.domains.peg import shapes
from mprrl.infra.quiet import import_quietly

p = import_quietly("pybullet", "pybullet build time:")  # its C code prints the line on import

N_JOINTS = 7
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])        # Nm (Franka datasheet)
SPEED_LIMIT = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])      # rad/s (panda.urdf)
TORQUE = p.TORQUE_CONTROL
EYE7 = np.eye(N_JOINTS)
ORIGIN = (0.0, 0.0, 0.0)
DOWN = (1.0, 0.0, 0.0, 0.0)   # quaternion (x, y, z, w) of Rx(pi): the peg's z axis pointing down


def yaw_quat(yaw):
    """Orientation of the peg frame pointing down, rotated by `yaw` about the world z axis."""
    return p.multiplyTransforms((0, 0, 0), p.getQuaternionFromEuler((0, 0, yaw)), (0, 0, 0), DOWN)[1]


def quat_yaw(quat):
    """Yaw of the peg's x axis projected on the world xy plane."""
    x, y, z, w = quat
    return math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def orientation_error(q_des, q_cur):
    """Rotation vector (world frame) taking q_cur to q_des: log(R_des R_cur^T)."""
    x1, y1, z1, w1 = q_des
    x2, y2, z2, w2 = -q_cur[0], -q_cur[1], -q_cur[2], q_cur[3]      # conjugate of q_cur
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    v = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                  w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    if w < 0:                      # the short way round
        w, v = -w, -v
    s = math.sqrt(v @ v)
    if s < 1e-12:
        return 2.0 * v
    return v * (2.0 * math.atan2(s, w) / s)


def _down_yaw_error(c, s, quat):
    """orientation_error(yaw_quat(yaw), quat) with (c, s) = (cos, sin)(yaw / 2), in plain floats.

    yaw_quat(yaw) = Rz(yaw) Rx(pi) = (c, s, 0, 0) as (x, y, z, w); the per-physics-step hot path.
    """
    x2, y2, z2, w2 = -quat[0], -quat[1], -quat[2], quat[3]
    w = -c * x2 - s * y2
    vx = c * w2 + s * z2
    vy = s * w2 - c * z2
    vz = c * y2 - s * x2
    if w < 0:
        w, vx, vy, vz = -w, -vx, -vy, -vz
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    k = 2.0 if n < 1e-12 else 2.0 * math.atan2(n, w) / n
    return vx * k, vy * k, vz * k


def pose_error(set_pos, set_yaw, pos, quat):
    """(6,) error of the tip pose (pos, quat) to the setpoint: position, rotation vector."""
    half = 0.5 * set_yaw
    return np.array([set_pos[0] - pos[0], set_pos[1] - pos[1], set_pos[2] - pos[2],
                     *_down_yaw_error(math.cos(half), math.sin(half), quat)])


def impedance_torque(J, M_inv, Lam, K, zeta, e, xdot, qdot, q, q_rest, k_null, g):
    """The torque law in one place (tests check it against an independent computation).

    Returns (tau_unclipped, D) with D the mass-scaled damping diagonal. Arguments are numpy arrays:
    J (6, 7), M_inv (7, 7), Lam (6, 6), K (6,), e (6,), xdot (6,), qdot/q/q_rest/g (7,).
    """
    D = 2.0 * zeta * np.sqrt(K * np.diag(Lam))
    F = K * e - D * xdot
    M = np.linalg.inv(M_inv)
    d_null = 2.0 * np.sqrt(k_null * np.diag(M))
    tau_null = k_null * (q_rest - q) - d_null * qdot
    Jbar = M_inv @ J.T @ Lam
    N_T = np.eye(N_JOINTS) - J.T @ Jbar.T
    return J.T @ F + N_T @ tau_null + g, D


class PandaSim:
    """One PyBullet world: the Panda with the peg of `shape`, the hole block, the controller."""

    def __init__(self, shape, env_cfg):
        self.shape, self.cfg = shape, env_cfg
        c = env_cfg
        self.dt = 1.0 / c["physics_hz"]
        self.hole_pos = np.array([c["hole_x"], c["hole_y"], c["hole_top_z"]])
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setTimeStep(self.dt, physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(numSolverIterations=c["solver_iterations"], deterministicOverlappingPairs=1,
                                    physicsClientId=cid)
        folder = shapes.asset_dir(shape, c)
        self.robot = p.loadURDF(str(folder / "robot.urdf"), useFixedBase=True,
                                flags=p.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=cid)
        self.hole = p.loadURDF(str(folder / "hole.urdf"), self.hole_pos.tolist(), useFixedBase=True,
                               physicsClientId=cid)
        names = [p.getJointInfo(self.robot, i, physicsClientId=cid)[1].decode()
                 for i in range(p.getNumJoints(self.robot, physicsClientId=cid))]
        self.joints = [names.index(f"panda_joint{i}") for i in range(1, 8)]
        self.peg_link = names.index("peg_joint")        # contacts and friction
        self.tip_link = names.index("peg_tip_joint")    # pose and Jacobian of the tip
        info = [p.getJointInfo(self.robot, j, physicsClientId=cid) for j in self.joints]
        self.q_low, self.q_high = np.array([i[8] for i in info]), np.array([i[9] for i in info])
        for body, link in ((self.robot, self.peg_link), (self.hole, -1)):
            p.changeDynamics(body, link, lateralFriction=c["friction"], spinningFriction=0.0,
                             rollingFriction=0.0, physicsClientId=cid)
        # Torque control: switch the default velocity motors off first.
        p.setJointMotorControlArray(self.robot, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * N_JOINTS,
                                    physicsClientId=cid)
        for j in self.joints:
            p.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             physicsClientId=cid)
        self.zeros7 = [0.0] * N_JOINTS
        # A wrist force sensor: the hand-to-peg joint's reaction force (cheap, unlike contact queries),
        # read with the joint states in one call per physics step.
        p.enableJointForceTorqueSensor(self.robot, self.peg_link, 1, physicsClientId=cid)
        self.sensed = self.joints + [self.peg_link]
        self.peg_weight = shapes.PEG_MASS * 9.81
        # Rest posture for the null space: the IK solution above the hole centre.
        self.q_rest = np.array([0.0, -0.3, 0.0, -2.4, 0.0, 2.1, math.pi / 4 - c["peg_mount_yaw"]])
        self.q_rest = self.solve_ik(self.hole_pos + [0, 0, c["init_height"]], 0.0)
        self.ws_low = self.hole_pos + np.array([-c["workspace_xy"], -c["workspace_xy"], c["workspace_z"][0]])
        self.ws_high = self.hole_pos + np.array([c["workspace_xy"], c["workspace_xy"], c["workspace_z"][1]])
        self.k_rot_xy = c["stiffness_rot_xy"]
        # Buffers of control_terms; their constant parts (the null-space rows of R) are set here.
        k_null = c["stiffness_null"]
        self.two_zeta, self.two_sqrt_k_null = 2.0 * c["damping_ratio"], 2.0 * math.sqrt(k_null)
        self.kkt = np.zeros((N_JOINTS + 6, N_JOINTS + 6))
        self.lhs = np.zeros((N_JOINTS, 12 + N_JOINTS))
        self.rhs = np.zeros((12 + N_JOINTS, 2 * N_JOINTS + 2))
        self.rhs[12:, :N_JOINTS] = -k_null * EYE7
        self.rhs[12:, 2 * N_JOINTS] = k_null * self.q_rest
        self.minus_d_null = np.einsum("ii->i", self.rhs[12:, N_JOINTS:2 * N_JOINTS])     # a view of the diagonal
        self.A = np.hstack([np.zeros((N_JOINTS, 2 * N_JOINTS + 2)), EYE7])                 # ... + g: identity
        self.saved = p.saveState(physicsClientId=cid)
        self.last_tau = np.zeros(N_JOINTS)

    # ---- state ----
    def joint_state(self):
        q, qdot, _, _ = zip(*p.getJointStates(self.robot, self.joints, self.client))
        return np.array(q), np.array(qdot)

    def tip_pose(self):
        """Peg tip position (3,) and orientation quaternion, world frame."""
        s = p.getLinkState(self.robot, self.tip_link, 0, 1, self.client)     # forward kinematics, no velocity
        return np.array(s[4]), s[5]

    def external_force_z(self, hand_on_peg, quat):
        """Upward external force on the peg (N, world z) from the wrist sensor reading.

        `hand_on_peg` is the force the hand applies to the peg in the peg frame (PyBullet's joint
        reaction force); at rest hand + contact + weight = 0, so contact_z = -(R f)_z + m g.
        """
        x, y, z, w = quat
        row_z = (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))   # 3rd row of R
        return -(row_z[0] * hand_on_peg[0] + row_z[1] * hand_on_peg[1] + row_z[2] * hand_on_peg[2]) + self.peg_weight

    def contact_force_z(self):
        """Upward contact force on the peg from the hole block (N), summed over contact points."""
        pts = p.getContactPoints(self.robot, self.hole, self.peg_link, -1, physicsClientId=self.client)
        return float(sum(c[9] * c[7][2] for c in pts))

    # ---- reset ----
    def set_joints(self, q):
        for j, v in zip(self.joints, q):
            p.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=self.client)

    def solve_ik(self, pos, yaw, iterations=8):
        """Joint angles placing the peg tip at pos with yaw (iterated IK from the rest posture)."""
        q = self.q_rest
        self.set_joints(q)
        orn = yaw_quat(yaw)
        for _ in range(iterations):
            sol = p.calculateInverseKinematics(
                self.robot, self.tip_link, pos.tolist(), orn, lowerLimits=self.q_low.tolist(),
                upperLimits=self.q_high.tolist(), jointRanges=(self.q_high - self.q_low).tolist(),
                restPoses=list(self.q_rest), maxNumIterations=200, residualThreshold=1e-9,
                physicsClientId=self.client)
            q = np.array(sol[:N_JOINTS])
            self.set_joints(q)
        return q

    def reset(self, tip_pos, tip_yaw):
        """Restore the initial world (contacts included, for determinism), place the peg, hold it."""
        p.restoreState(self.saved, physicsClientId=self.client)
        self.solve_ik(np.asarray(tip_pos, float), tip_yaw)
        pos, quat = self.tip_pose()
        self.setpoint = pos.copy()
        self.setpoint_yaw = quat_yaw(quat)
        self.last_tau = np.zeros(N_JOINTS)

    # ---- control ----
    def control_terms(self, K, q0, J, M, e_from, e_to):
        """The torque law held for one control step as one matrix: tau_i = A @ [q, qdot, 1, f_i, g].

        Within the step the tip's pose error is linear in q and in f = i / n_steps,
        e = e_from + f (e_to - e_from) - J (q - q0) (e_from, e_to: the errors at q0 to the old setpoint
        and to the target), and xdot = J qdot, so `impedance_torque` J^T (K e - D J qdot) + N^T tau_null + g
        is  [J^T K, J^T D, N^T] @ R [q, qdot, 1, f] + g  with R's rows
            K rows     [-J,   0,          e_from + J q0, e_to - e_from]
            D rows     [ 0,  -J,          0,             0            ]
            null rows  [-k I, -diag(d_n), k q_rest,      0            ]   (tau_null = k (q_rest - q) - d_n qdot)
        (tested). Returns (A (7, 23), D (6,)); A is a buffer the next call overwrites.
        """
        n = N_JOINTS
        kkt = self.kkt        # [[M, J^T], [J, 0]]^-1 = [[., Jbar], [Jbar^T, -Lambda]]: one inverse for both
        kkt[:n, :n], kkt[:n, n:], kkt[n:, :n] = M, J.T, J
        inv = np.linalg.inv(kkt)
        D = self.two_zeta * np.sqrt(K * -inv.diagonal()[n:])
        lhs, R = self.lhs, self.rhs
        np.multiply(J.T, K, out=lhs[:, :6])
        np.multiply(J.T, D, out=lhs[:, 6:12])
        np.subtract(EYE7, J.T @ inv[n:, :n], out=lhs[:, 12:])              # N^T = I - J^T Jbar^T
        np.negative(J, out=R[:6, :n])
        np.negative(J, out=R[6:12, n:2 * n])
        R[:6, 2 * n] = e_from + J @ q0
        R[:6, 2 * n + 1] = e_to - e_from
        np.multiply(np.sqrt(M.diagonal()), -self.two_sqrt_k_null, out=self.minus_d_null)
        np.matmul(lhs, R, out=self.A[:, :2 * n + 2])
        return self.A, D

    def control_step(self, target_pos, target_yaw, k_trans, k_yaw, n_steps):
        """Move the setpoint linearly to the (clamped) target over n_steps physics steps.

        k_trans (3,) N/m and k_yaw Nm/rad are the stiffness for this control step. Returns the
        external force on the peg along world z (N, upward positive) measured by the wrist sensor
        and averaged over the control step (a low-passed force reading, friction included).
        """
        c, cid, robot, joints, sensed = self.cfg, self.client, self.robot, self.joints, self.sensed
        target_pos = np.minimum(np.maximum(target_pos, self.ws_low), self.ws_high)
        target_yaw = min(max(float(target_yaw), -c["workspace_yaw"]), c["workspace_yaw"])
        K = np.array([k_trans[0], k_trans[1], k_trans[2], self.k_rot_xy, self.k_rot_xy, k_yaw], dtype=float)
        # pybullet calls here pass the client positionally: keywords cost ~1 us per call.
        states = p.getJointStates(robot, sensed, cid)
        q0 = [s[0] for s in states[:N_JOINTS]]
        pos, quat = self.tip_pose()
        A, _ = self.control_terms(K, np.array(q0), self.jacobian(q0), self.mass_matrix(q0),
                                  pose_error(self.setpoint, self.setpoint_yaw, pos, quat),
                                  pose_error(target_pos, target_yaw, pos, quat))
        zeros, lim, neg_lim, maximum, minimum = self.zeros7, TORQUE_LIMIT, -TORQUE_LIMIT, np.maximum, np.minimum
        fx = fy = fz = 0.0          # wrist force, summed over the control step
        for i in range(1, n_steps + 1):
            q, qdot, _, _ = zip(*states[:N_JOINTS])
            g = p.calculateInverseDynamics(robot, q, qdot, zeros, 0, cid)     # flags 0
            tau = A.dot(q + qdot + (1.0, i / n_steps) + g)
            minimum(maximum(tau, neg_lim, out=tau), lim, out=tau)
            p.setJointMotorControlArray(robot, joints, TORQUE, forces=tau.tolist(), physicsClientId=cid)
            p.stepSimulation(cid)
            states = p.getJointStates(robot, sensed, cid)      # the next q, qdot and the wrist sensor
            f = states[N_JOINTS][2]
            fx, fy, fz = fx + f[0], fy + f[1], fz + f[2]
        self.last_tau = tau
        self.setpoint, self.setpoint_yaw = target_pos, target_yaw
        return self.external_force_z((fx / n_steps, fy / n_steps, fz / n_steps), self.tip_pose()[1])

    def mass_matrix(self, q):
        return np.array(p.calculateMassMatrix(self.robot, list(q), 0, self.client))[:N_JOINTS, :N_JOINTS]

    def jacobian(self, q):
        """6x7 geometric Jacobian of the peg tip (linear; angular), world frame."""
        lin, ang = p.calculateJacobian(self.robot, self.tip_link, ORIGIN, list(q), self.zeros7, self.zeros7,
                                       self.client)
        return np.array(lin + ang)[:, :N_JOINTS]

    def close(self):
        if self.client is not None:
            p.disconnect(physicsClientId=self.client)
            self.client = None
