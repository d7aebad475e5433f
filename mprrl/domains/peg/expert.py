"""The scripted experts that demonstrate peg-in-hole for stage 01 (`demos.expert`: field | spiral).

field (FieldExpert, the default from peg v3): a stationary policy. Its noiseless action is a function of
the observation and the controller's setpoint alone (field_action): the same (obs, setpoint) gives the same
action whatever came before, so a skill prior p(z|s) can represent it. The setpoint is not in the
observation (q, qdot, tip offset, yaw, f_z); the expert reads it as the spiral one does. The mode is read off
the observation (field_mode): insert when deeper than stuck_depth; on the rim (tip below rim_height) lift if
the yaw is off its fit by more than rim_yaw_tolerance, else search if pressed, else hold; above it descend
when over the estimate and within descend_yaw_tolerance (still turning, stiff yaw), else approach: demos meet
the rim misaligned and recover, as a skill prior that descends early must. The yaw goal is the nearest
symmetric yaw of the current yaw; the search moves the setpoint one step along the Archimedean spiral
through the setpoint's own offset (spiral_field), so its angle is where the setpoint is.

spiral (ScriptedExpert, v1 and v2): a phase machine with hidden state (phase, stuck counter, spiral angle,
yaw goal fixed at the first step). It knows the hole only through the observation, whose tip offset is
relative to the robot's hole estimate (`env.hole_estimate_error`, v2), plus an optional private error of its own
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

from mprrl.domains.peg.probe import SweepProbe
from mprrl.domains.peg.shapes import SYMMETRY


def nearest_symmetric_yaw(yaw, shape, limit=math.inf):
    """The yaw (hole frame) closest to `yaw` at which the peg of `shape` fits, among those within +-limit (the
    setpoint's reach, env.workspace_yaw: at an init_yaw_range of +-90 deg the triangle's 120 deg is not)."""
    sym = SYMMETRY[shape]
    if sym == 0:
        return yaw
    k = round(yaw / sym)
    while abs(k * sym) > limit:  # 0 always fits, so this ends
        k -= int(math.copysign(1, k))
    return k * sym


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


# ---- the field expert (peg v3): a stationary policy of the observation and the setpoint ----
def spiral_field(offset, pitch, step, radius):
    """The search's next setpoint xy from the setpoint's offset `offset` (m) to the estimate: `step` of arc
    along the Archimedean spiral of `pitch` through it (r grows by pitch per turn), back to the estimate
    beyond `radius`. The setpoint's own polar angle and radius carry the spiral's state: nothing is kept."""
    r = float(np.hypot(*offset))
    if r > radius:
        return np.zeros(2)
    turn = step / max(r, pitch)
    r, phi = r + pitch * turn / (2 * math.pi), math.atan2(offset[1], offset[0]) + turn
    return r * np.array([math.cos(phi), math.sin(phi)])


def field_mode(obs, shape, c, limit=math.inf):
    """What the field expert does at this observation: approach | descend | lift | hold | search | insert.

    On the rim: lift when the yaw is off its fit by more than rim_yaw_tolerance (it turns above the rim, where
    no rim friction holds it), else search when pressed, hold when not (a bounce). Above the rim: descend when
    over the estimate and within descend_yaw_tolerance (still turning, stiff yaw), else approach. limit: the
    reachable fits' bound (nearest_symmetric_yaw)."""
    tip, force_z, yaw_error = obs[14:17], float(obs[18]), fit_error(float(obs[17]), shape, limit)
    if -tip[2] > c.stuck_depth:
        return "insert"
    if tip[2] < c.rim_height:
        if yaw_error > c.rim_yaw_tolerance:
            return "lift"
        return "search" if force_z > 0.5 * c.descend_force else "hold"
    close = np.hypot(*tip[:2]) < c.xy_tolerance
    low = tip[2] < c.approach_height + 0.002
    return "descend" if close and low and yaw_error < c.descend_yaw_tolerance else "approach"


def fit_error(yaw, shape, limit=math.inf):
    """|yaw - its nearest fitting yaw (within +-limit)| (rad): 0 for the circle."""
    return abs(yaw - nearest_symmetric_yaw(yaw, shape, limit))


def field_action(obs, setpoint, shape, c, ec, stiffness_action):
    """The field expert's noiseless action (8,): a function of the observation and the setpoint (sp, sp_yaw).

    The setpoint's change towards the mode's target, as ScriptedExpert's; the yaw goal is the nearest
    symmetric yaw of the current yaw, so it needs no memory either."""
    tip, yaw = obs[14:17].astype(np.float64), float(obs[17])
    sp, sp_yaw = setpoint
    mode = field_mode(obs, shape, c, ec.workspace_yaw)
    z, k_z = tip[2] - c.descend_force / c.insert_trans_z, c.insert_trans_z    # press down with descend_force
    if mode in ("approach", "lift"):          # lift: off the rim to approach height, turning there
        xy, z, k_xy, k_z, k_yaw = np.zeros(2), c.approach_height, c.stiff_trans, c.stiff_trans, c.stiff_yaw
    elif mode == "descend":
        xy, k_xy, k_yaw = np.zeros(2), c.compliant_trans, c.stiff_yaw
    elif mode == "search":
        xy = spiral_field(sp[:2], c.spiral_pitch, c.spiral_step, c.search_radius)
        k_xy, k_yaw = c.compliant_trans, c.compliant_yaw
    else:                                     # hold: stay; insert: follow the walls
        xy, k_xy, k_yaw = (sp[:2] if mode == "hold" else tip[:2]), c.compliant_trans, c.compliant_yaw
    yaw_goal = nearest_symmetric_yaw(yaw, shape, ec.workspace_yaw)
    move = np.append((np.append(xy, z) - sp) / ec.max_step_xyz, (yaw_goal - sp_yaw) / ec.max_step_yaw)
    return np.concatenate([np.clip(move, -1, 1), stiffness_action([k_xy, k_xy, k_z], k_yaw)])


class FieldExpert:
    """reset(rng) / act(obs) as ScriptedExpert, acting by field_action; the rng only draws its noise."""

    def __init__(self, env, demos_cfg):
        if demos_cfg.estimate_error > 0:
            raise ValueError("demos.estimate_error > 0 is a private per-episode estimate: hidden state the "
                             "field expert does not keep; use demos.expert: spiral (v1)")
        self.env, self.c, self.shape = env, demos_cfg, env.shape

    def reset(self, rng):
        self.rng = rng

    def act(self, obs):
        c = self.c
        a = field_action(obs, self.env.setpoint(), self.shape, c, self.env.cfg, self.env.stiffness_action)
        noise = np.append(c.action_noise * self.rng.standard_normal(4),
                          c.stiffness_noise * self.rng.standard_normal(4))
        return np.clip(a + noise, -1, 1).astype(np.float32)


def make_expert(env, demos_cfg, probe=False):
    """demos.expert's expert of env's shape, or the probe of demos.probe (sweep: probe.py; spiral: the script
    with its drawn yaw goal)."""
    if probe and demos_cfg.probe == "sweep":
        return SweepProbe(env, demos_cfg)
    if probe or demos_cfg.expert == "spiral":
        return ScriptedExpert(env, demos_cfg, probe=probe)
    return FieldExpert(env, demos_cfg)
