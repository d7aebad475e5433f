"""The sweep probe: the shared policy whose episodes train the dynamics discriminator (`demos.probe: sweep`).

Why: the shapes differ only in contact, and mostly at the hole: a peg drops in where its hole's symmetry
fits its yaw (circle anywhere, hexagon every 60 deg, square every 90, triangle every 120), and once in, a
polygon's yaw is stopped by the walls while the circle's turns freely. The spiral probe (v1, v2) holds one
drawn yaw all episode, so a polygon rarely drops in and its contact transitions, pressed on the flat rim,
are alike in every shape (the v2 dynamics discriminator: 0.39-0.52 in contact, chance 0.33).

What it does, per episode: from the first action on, the setpoint's yaw sweeps back and forth, a triangle
wave of `probe_sweep_amplitude` about the episode's first observed yaw (uniform in the initial yaw range, the
same in every shape's env for a reset seed: no time is spent turning to a drawn yaw), at `probe_sweep_rate`
rad per action, starting in a direction drawn from its rng. Meanwhile:
  1. approach: over the estimate, `approach_height` above the rim; stiff.
  2. sweep: press down with `probe_force`, compliant (so the walls can turn and centre the peg), while the
     tip's setpoint runs the search spiral around the estimate (the estimate is off by up to
     env.hole_estimate_error, more than the clearance).
  3. in the hole (deeper than stuck_depth): keep pressing, following the walls laterally.
It reads only the observation, the controller's setpoint and its rng, never the env's shape, so with the
same rng seed and reset seed it commands the same thing in every shape's env until their contact dynamics
make the states differ.
"""
import math

import numpy as np


def triangle_wave(s):
    """A triangle wave of period 4 and amplitude 1 (0 at s = 0, rising): the sweep's yaw profile, whose
    constant speed keeps the yaw command at one rate (no slow turning points as a sine's)."""
    s = (s + 1) % 4 - 1
    return s if s <= 1 else 2 - s


def spiral_point(theta, pitch):
    """The Archimedean spiral's point (m, from the estimate) at angle theta: r = pitch * theta / 2 pi."""
    r = pitch * theta / (2 * math.pi)
    return r * np.array([math.cos(theta), math.sin(theta)])


class SweepProbe:
    """reset(rng) / act(obs) as the experts; the only state is the phase, the sweep's and the spiral's
    progress (counted in actions, so alike in every shape until the observations differ)."""

    def __init__(self, env, demos_cfg):
        self.env, self.c = env, demos_cfg

    def reset(self, rng):
        """Draw the sweep's starting direction (its noise stream too) from rng; the centre is the first yaw."""
        self.rng, self.yaw_centre = rng, None
        self.direction = 1.0 if rng.uniform() < 0.5 else -1.0
        self.phase, self.sweep, self.theta = "approach", 0.0, 0.0

    def next_phase(self, tip):
        """approach -> sweep once over the estimate at approach height; -> inside once the tip is deeper
        than stuck_depth (and back to sweep if it comes out)."""
        c = self.c
        if self.phase == "approach":
            if np.hypot(*tip[:2]) < c.xy_tolerance and tip[2] < c.approach_height + 0.002:
                self.phase = "sweep"
        elif self.phase in ("sweep", "inside"):
            self.phase = "inside" if -tip[2] > c.stuck_depth else "sweep"
        return self.phase

    def sweep_yaw(self):
        """The sweep's next yaw goal: one step of probe_sweep_rate along the triangle wave about the centre."""
        c = self.c
        amplitude = max(c.probe_sweep_amplitude, 1e-9)
        self.sweep += c.probe_sweep_rate / amplitude
        return self.yaw_centre + self.direction * c.probe_sweep_amplitude * triangle_wave(self.sweep)

    def search_xy(self):
        """The search spiral's next point around the estimate (ScriptedExpert's arc step and pitch), back to
        the estimate once past any plausible estimate error."""
        c, ec = self.c, self.env.cfg
        r = c.spiral_pitch * self.theta / (2 * math.pi)
        self.theta += c.spiral_step / max(r, c.spiral_pitch)
        if r > 2 * ec.hole_estimate_error + 0.003:
            self.theta = 0.0
        return spiral_point(self.theta, c.spiral_pitch)

    def act(self, obs):
        """The setpoint change towards the phase's targets (clipped to the action range) plus noise."""
        c, ec = self.c, self.env.cfg
        tip, yaw = obs[14:17].astype(np.float64), float(obs[17])
        sp, sp_yaw = self.env.setpoint()
        if self.yaw_centre is None:
            self.yaw_centre = yaw
        phase, yaw_goal = self.next_phase(tip), self.sweep_yaw()
        if phase == "approach":
            xy, z = np.zeros(2), c.approach_height
            k_xy, k_z, k_yaw = c.stiff_trans, c.stiff_trans, c.stiff_yaw
        else:
            xy = self.search_xy() if phase == "sweep" else tip[:2]
            z = tip[2] - c.probe_force / c.insert_trans_z
            k_xy, k_z, k_yaw = c.compliant_trans, c.insert_trans_z, c.probe_yaw_stiffness
        move = np.append((np.append(xy, z) - sp) / ec.max_step_xyz, (yaw_goal - sp_yaw) / ec.max_step_yaw)
        move = np.clip(move, -1, 1) + c.action_noise * self.rng.standard_normal(4)
        stiff = self.env.stiffness_action([k_xy, k_xy, k_z], k_yaw)
        stiff = stiff + c.stiffness_noise * self.rng.standard_normal(4)
        return np.clip(np.concatenate([move, stiff]), -1, 1).astype(np.float32)
