"""PegInHoleEnv: the gymnasium environment of one shape's peg-in-hole task.

Action (8,) in [-1, 1]:  dx, dy, dz (x max_step_xyz m), dyaw (x max_step_yaw rad) move the
    equilibrium pose of the impedance controller; k_x, k_y, k_z, k_yaw map affinely into
    stiffness_trans (N/m) and stiffness_yaw (Nm/rad). One action is held for action_repeat physics
    steps (1/24 s by default).
Observation (19,) float32:  q (7, rad), qdot (7, rad/s), peg-tip position minus the robot's
    ESTIMATE of the hole's rim centre (3, m), peg yaw minus hole yaw wrapped to [-pi, pi) (1, rad),
    contact force z on the peg (1, N, upward external force on the peg from the wrist force sensor,
    averaged over the control step); with env.observe_setpoint (23,): then the controller's
    setpoint minus the tip (3, m; yaw 1, rad), the equilibrium the robot's own actions have integrated,
    which the robot knows and the field expert acts on (default false: measured no better for P2).
Hole estimate (information parity, docs/method.md): at reset the robot's estimate of the rim centre
    is drawn as the true one plus an error uniform in a disc of radius hole_estimate_error (xy only:
    the height and the yaw are exact). Whatever acts or learns sees the hole only through it;
    info["true_offset"] (tip minus the true rim centre) is for analysis only.
Reward: -reward_dist_scale * |tip - estimated goal| with the goal on the estimated hole axis at
    success_depth, plus success_bonus when the tip reaches success_depth in the TRUE hole (the episode
    then terminates); truncated after episode_steps actions.

For learners outside the kit:
  Scaled observation: `ScaledObservation(env)` (or `scaled_obs=True` in gymnasium.make) returns the
    observation divided by OBS_SCALE, the fixed physical scales below (O(1) entries). The kit's own
    networks divide by the same OBS_SCALE inside (nets.Scaled), so they take the raw observation.
  Registration: importing this module registers ENV_ID ("mprrl/PegInHole-v0", the shape as a keyword)
    and one id per shape (SHAPE_IDS, e.g. "mprrl/PegInHoleHexagon-v0"), entry point `make_env`:
        gymnasium.make("mprrl/PegInHole-v0", shape="hexagon", scaled_obs=True)
    Other keywords are env overrides of params.yaml (friction=0.5, ...). The TimeLimit wrapper that
    gymnasium.make adds has max_episode_steps = params.yaml's env.episode_steps, the same number at
    which the env truncates itself; if you override episode_steps, pass max_episode_steps equal to it
    (the episode ends at the smaller of the two).
"""
import math

import gymnasium as gym
import numpy as np

from mprrl.infra import config
from mprrl.domains.peg import shapes
from mprrl.domains.peg.ids import ENV_ID, SHAPE_IDS, env_config, register_envs  # noqa: F401 (the ids)
from mprrl.domains.peg.sim import PandaSim, p, quat_yaw  # p: pybullet, imported quietly

# Fixed physical scales of the observation (networks divide by these to see O(1) inputs):
# joint angles ~1 rad, joint speeds ~0.5 rad/s, tip offset ~2 cm (the initial offsets),
# yaw offset ~1 rad (the initial range, +-60 deg; aligned square +-90 deg), contact force ~20 N;
# with observe_setpoint the setpoint's lead ~1 cm (pressing: descend_force / k_z = 1 cm below the tip;
# search: 4-7 mm ahead) and ~0.05 rad in yaw (about one max_step_yaw).
BASE_OBS_SCALE = np.array([1.0] * 7 + [0.5] * 7 + [0.02, 0.02, 0.02] + [1.0] + [20.0], dtype=np.float32)
SETPOINT_OBS_SCALE = np.array([0.01, 0.01, 0.01, 0.05], dtype=np.float32)
FORCE_Z = 18  # the index of f_z in either layout (the setpoint's lead is appended after it)
TIP_OFFSET, YAW_OFFSET = slice(14, 17), 17  # the tip's offset to the rim centre (m), the yaw offset (rad)
ACT_DIM = 8


def observation_scale(observe_setpoint):
    """The observation's fixed scales under env.observe_setpoint (its length is the observation's size)."""
    return np.concatenate([BASE_OBS_SCALE, SETPOINT_OBS_SCALE]) if observe_setpoint else BASE_OBS_SCALE


def default_observe_setpoint():
    """The default profile's env.observe_setpoint (True if params.yaml is broken: the stage reports that)."""
    try:
        return env_config({}).observe_setpoint
    except config.ConfigError:
        return True


# The default profile's layout (gymnasium registration, outside learners); an env's own is env.obs_scale.
OBS_SCALE = observation_scale(default_observe_setpoint())
OBS_DIM = len(OBS_SCALE)


class PegInHoleEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 24}
    EPISODE_INFO = ("insertion_depth",)  # what stage 04 logs of an episode's last info besides success (m)

    def __init__(self, shape, render_mode=None, **overrides):
        if shape not in shapes.SHAPES:
            raise ValueError(f"unknown shape {shape!r}; expected one of {shapes.SHAPES}")
        assert render_mode in (None, "rgb_array"), render_mode
        self.shape, self.render_mode = shape, render_mode
        self.cfg = c = env_config(overrides)
        self.sim = PandaSim(shape, c)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
        self.obs_scale = observation_scale(c.observe_setpoint)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, self.obs_scale.shape, np.float32)
        self.hole_estimate = self.sim.hole_pos.copy()   # redrawn at every reset
        self.k_trans, self.k_yaw = np.array(c.stiffness_trans), np.array(c.stiffness_yaw)
        self.t, self.force_z = 0, 0.0

    # ---- helpers ----
    def stiffness(self, action):
        """Stiffness coefficients of an action: (k_xyz (3,) N/m, k_yaw Nm/rad)."""
        u = (np.clip(action[4:8], -1, 1) + 1) / 2
        k = self.k_trans[0] + u[:3] * (self.k_trans[1] - self.k_trans[0])
        return k, float(self.k_yaw[0] + u[3] * (self.k_yaw[1] - self.k_yaw[0]))

    def stiffness_action(self, k_trans, k_yaw):
        """The inverse of `stiffness`: action coefficients in [-1, 1] giving these stiffnesses."""
        a = 2 * (np.asarray(k_trans, float) - self.k_trans[0]) / (self.k_trans[1] - self.k_trans[0]) - 1
        b = 2 * (k_yaw - self.k_yaw[0]) / (self.k_yaw[1] - self.k_yaw[0]) - 1
        return np.clip(np.append(a, b), -1, 1)

    def tip(self):
        """Peg tip position relative to the estimated hole rim centre (m) and yaw offset (rad)."""
        pos, quat = self.sim.tip_pose()
        yaw = (quat_yaw(quat) + math.pi) % (2 * math.pi) - math.pi
        return pos - self.hole_estimate, yaw

    def setpoint(self):
        """Equilibrium pose relative to the estimated hole (position (3,), yaw): what the expert reads."""
        return self.sim.setpoint - self.hole_estimate, self.sim.setpoint_yaw

    def _obs(self):
        q, qdot = self.sim.joint_state()
        offset, yaw = self.tip()
        parts = [q, qdot, offset, [yaw, self.force_z]]
        if self.cfg.observe_setpoint:
            sp, sp_yaw = self.setpoint()
            lead_yaw = (sp_yaw - yaw + math.pi) % (2 * math.pi) - math.pi
            parts.append(np.append(sp - offset, lead_yaw))   # the setpoint's lead over the tip
        return np.concatenate(parts).astype(np.float32)

    def _info(self, tip_pos):
        depth = float(self.sim.hole_pos[2] - tip_pos[2])   # the estimate's height is exact
        return {"success": bool(depth >= self.cfg.success_depth), "insertion_depth": depth,
                "contact_force_z": self.force_z, "true_offset": tip_pos - self.sim.hole_pos}

    # ---- gymnasium API ----
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        c, rng = self.cfg, self.np_random
        r = c.init_xy_radius * math.sqrt(rng.uniform())
        phi = rng.uniform(-math.pi, math.pi)
        yaw = rng.uniform(-c.init_yaw_range, c.init_yaw_range)
        start = self.sim.hole_pos + np.array([r * math.cos(phi), r * math.sin(phi), c.init_height])
        r_est = c.hole_estimate_error * math.sqrt(rng.uniform())   # drawn after the start: v1 (0) is unchanged
        phi_est = rng.uniform(-math.pi, math.pi)
        self.hole_estimate = self.sim.hole_pos + np.array([r_est * math.cos(phi_est), r_est * math.sin(phi_est), 0.0])
        self.sim.reset(start, yaw)
        self.t, self.force_z = 0, 0.0
        return self._obs(), self._info(self.sim.tip_pose()[0])

    def step(self, action):
        c = self.cfg
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        sp, sp_yaw = self.sim.setpoint, self.sim.setpoint_yaw
        target = sp + a[:3] * c.max_step_xyz
        target_yaw = sp_yaw + a[3] * c.max_step_yaw
        k_xyz, k_yaw = self.stiffness(a)
        self.force_z = self.sim.control_step(target, target_yaw, k_xyz, k_yaw, c.action_repeat)
        self.t += 1
        pos = self.sim.tip_pose()[0]
        info = self._info(pos)
        goal = self.hole_estimate - np.array([0.0, 0.0, c.success_depth])
        reward = -c.reward_dist_scale * float(np.linalg.norm(pos - goal))
        if info["success"]:
            reward += c.success_bonus
        truncated = self.t >= c.episode_steps and not info["success"]
        return self._obs(), reward, info["success"], truncated, info

    def render(self, width=320, height=240):
        """RGB image (H, W, 3) uint8 of the peg and hole, TinyRenderer (works headless)."""
        cid, target = self.sim.client, self.sim.hole_pos + [0.0, 0.0, 0.06]
        view = p.computeViewMatrixFromYawPitchRoll(target.tolist(), 0.45, 50, -35, 0, 2, physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(45, width / height, 0.01, 3.0, physicsClientId=cid)
        img = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)[2]
        return np.asarray(img, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self):
        self.sim.close()


# ---- for learners outside the kit: the scaled observation and gymnasium registration ----
class ScaledObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The observation divided by OBS_SCALE: what the kit's networks see inside, for outside learners."""

    def __init__(self, env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, env.observation_space.shape, np.float32)

    def observation(self, obs):
        return (obs / self.env.unwrapped.obs_scale).astype(np.float32)


def make_env(shape, render_mode=None, scaled_obs=False, **overrides):
    """The registered ids' entry point: PegInHoleEnv, wrapped in ScaledObservation if scaled_obs."""
    env = PegInHoleEnv(shape, render_mode=render_mode, **overrides)
    return ScaledObservation(env) if scaled_obs else env


register_envs()  # importing the env module registers its ids, as `import mprrl` does
