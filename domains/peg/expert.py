"""The scripted expert that demonstrates peg-in-hole for stage 01.

It knows the hole only through the observation, whose tip offset is relative to the robot's hole
estimate (`env.hole_estimate_error`, v2), plus an optional private error of its own
(`demos.estimate_error`, v1's setting), so like a robot with an imperfect hole estimate it searches:
  1. approach: move over the estimated hole centre, `approach_height` above the rim, and turn the
     peg to the nearest symmetric yaw of its shape; stiff.
  2. descend: press down with `descend_force` (the setpoint is placed force / k_z below the tip),
     compliant laterally; if the peg is stopped on the rim for `stuck_steps` actions -> search.
  3. search: an Archimedean spiral of the tip around the estimated centre while pressing down, until
     the peg drops in (depth > stuck_depth).
  4. insert: push down, compliant laterally so the walls centre the peg, until success.
Every action is the setpoint change that realises the phase's target, clipped to the action range,
plus Gaussian noise (`action_noise`, `stiffness_noise`) so demonstrations vary.
The expert reads the observation and the controller's setpoint (env.setpoint(), relative to the
same estimate), which a real demonstrator commanding the robot would know; nothing else of the env.

probe=True makes the shared probe policy of the dynamics discriminator: the same script, but its yaw
goal is drawn per episode from its rng (uniform in the initial yaw range) instead of its shape's
nearest fit, so with the same rng seed it commands the same thing in every shape's env and the
transitions differ only through the contact dynamics.
"""
import math

import numpy as np

from domains.peg.shapes import SYMMETRY


def nearest_symmetric_yaw(yaw, shape):
    """The yaw (hole frame) closest to `yaw` at which the peg of `shape` fits."""
    sym = SYMMETRY[shape]
    return yaw if sym == 0 else sym * round(yaw / sym)


class ScriptedExpert:
    def __init__(self, env, demos_cfg, probe=False):
        self.env, self.c, self.probe = env, demos_cfg, probe
        self.shape = env.shape

    def reset(self, rng):
        """Start an episode: draw this episode's hole-position error and noise stream from rng."""
        self.rng = rng
        r = self.c.estimate_error * math.sqrt(rng.uniform())
        phi = rng.uniform(-math.pi, math.pi)
        self.est = np.array([r * math.cos(phi), r * math.sin(phi)])   # believed hole centre (hole frame)
        self.phase, self.stuck, self.theta = "approach", 0, 0.0
        yaw_range = self.env.cfg.init_yaw_range
        self.yaw_goal = float(rng.uniform(-yaw_range, yaw_range)) if self.probe else None

    def act(self, obs):
        c, env = self.c, self.env
        ec = env.cfg
        tip, yaw, force_z = obs[14:17].astype(np.float64), float(obs[17]), float(obs[18])
        sp, sp_yaw = env.setpoint()
        depth = -tip[2]
        if self.yaw_goal is None:
            self.yaw_goal = nearest_symmetric_yaw(yaw, self.shape)

        # ---- phase transitions ----
        if self.phase == "approach":
            close = np.linalg.norm(tip[:2] - self.est) < c.xy_tolerance
            aligned = abs(yaw - self.yaw_goal) < c.yaw_tolerance or (SYMMETRY[self.shape] == 0 and not self.probe)
            if close and aligned and tip[2] < c.approach_height + 0.002:
                self.phase = "descend"
        if self.phase in ("descend", "search") and depth > c.stuck_depth:
            self.phase = "insert"
        if self.phase == "descend":
            self.stuck = self.stuck + 1 if force_z > 0.5 * c.descend_force else 0
            if self.stuck >= c.stuck_steps:
                self.phase, self.theta = "search", 0.0

        # ---- targets of the phase: tip xy, tip z (or a pressing force), stiffness ----
        k_z = c.insert_trans_z
        if self.phase == "approach":
            xy, z = self.est, c.approach_height
            k_xy, k_z, k_yaw = c.stiff_trans, c.stiff_trans, c.stiff_yaw
        else:
            if self.phase == "search":
                # Archimedean spiral r = pitch * theta / 2 pi, advancing a fixed arc length per action.
                r = c.spiral_pitch * self.theta / (2 * math.pi)
                self.theta += c.spiral_step / max(r, c.spiral_pitch)
                if r > 2 * (ec.hole_estimate_error + c.estimate_error) + 0.003:
                    self.theta = 0.0          # went past any plausible error (its bound is known): start again
                xy = self.est + r * np.array([math.cos(self.theta), math.sin(self.theta)])
            elif self.phase == "descend":
                xy = self.est
            else:                             # insert: follow the walls
                xy = tip[:2]
            z = tip[2] - c.descend_force / k_z
            k_xy, k_yaw = c.compliant_trans, c.compliant_yaw
            if self.phase == "descend":
                k_yaw = c.stiff_yaw

        # ---- action: the setpoint change towards the targets, plus noise ----
        move = np.empty(4)
        move[:2] = (xy - sp[:2]) / ec.max_step_xyz
        move[2] = (z - sp[2]) / ec.max_step_xyz
        move[3] = (self.yaw_goal - sp_yaw) / ec.max_step_yaw
        move = np.clip(move, -1, 1) + c.action_noise * self.rng.standard_normal(4)
        stiff = env.stiffness_action([k_xy, k_xy, k_z], k_yaw) + c.stiffness_noise * self.rng.standard_normal(4)
        return np.clip(np.concatenate([move, stiff]), -1, 1).astype(np.float32)
