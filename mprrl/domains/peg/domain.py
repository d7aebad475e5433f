"""The peg domain: peg-in-hole on a Franka Panda in PyBullet, four peg/hole shapes (the paper's family).

What the stages ask of a domain (mprrl/domains/__init__.py lists it); the simulation lives in shapes.py,
sim.py and env.py, the scripted expert and the shared probe in expert.py, the figures of stage 05
that only a peg has (10 waypoints, weights against yaw misalignment) in figures.py, the privileged oracle weights
(the best single prior per bin of the raw yaw, measured in stage 03b) in oracle.py.
"""
from pathlib import Path

from mprrl.domains.peg import expert as _expert
from mprrl.domains.peg import oracle as _oracle
from mprrl.domains.peg.env import ACT_DIM, FORCE_Z, OBS_DIM, PegInHoleEnv, observation_scale  # noqa: F401
from mprrl.domains.peg.shapes import SHAPES as TASKS  # noqa: F401

_HERE = Path(__file__).resolve().parent
FIT_CHANNELS = {"yaw": 3}  # stage 02's fit metrics: the sign of the yaw command (env.py's action layout)
CODE = {"env": [_HERE / f"{m}.py" for m in ("shapes", "sim", "env")],
        "expert": [_HERE / f"{m}.py" for m in ("expert", "probe")],  # the experts and the probe (probe.py)
        "oracle": [_HERE / "oracle.py"]}  # oracle_weights (its table is an input: oracle_inputs)


def obs_scale(env_cfg):
    """The observation's fixed physical scales (1 rad, 0.5 rad/s, 2 cm, 1 rad, 20 N; with
    env.observe_setpoint the setpoint's lead: 1 cm, 0.05 rad)."""
    return observation_scale(env_cfg.observe_setpoint)


def obs_dim(env_cfg):
    """The observation's size under these settings: 19, or 23 with env.observe_setpoint (OBS_DIM: the default's)."""
    return len(obs_scale(env_cfg))


def make_env(task, env_cfg, starts="task", render_mode=None):
    """The shape's PegInHoleEnv. Demos and probes start as the task does (above the hole)."""
    return PegInHoleEnv(task, render_mode=render_mode, **env_cfg)


def make_expert(env, demos_cfg, probe=False):
    """The scripted expert of env's shape (demos.expert: field | spiral), or (probe) the shared probe: the
    spiral script with a yaw goal drawn from its rng instead of the shape's nearest fit, so it commands the
    same in every shape."""
    return _expert.make_expert(env, demos_cfg, probe=probe)


def split(cfg, priors, obs, act, next_obs):
    """Transitions in contact (|f_z| above discriminator.contact_threshold at s or s') and in free space:
    the shapes differ only in contact, so that is where D can tell them apart."""
    threshold = cfg.discriminator.contact_threshold
    force, force_next = abs(obs[:, FORCE_Z]), abs(next_obs[:, FORCE_Z])
    return (force > threshold) | (force_next > threshold), ("contact", "free")


# ---- the privileged oracle weights and the peg's own gate (03b_check_gates.py; oracle.py) ----
def oracle_weights(cfg, case):
    """The privileged weights of mprrl_oracle_w: obs -> float32 one-hot [m] over cfg.cases[case] on the best single
    prior of the bin of the peg's current raw yaw (stage 03b's table), uniform where no prior succeeds there."""
    return _oracle.oracle_weights(cfg, case)


def oracle_inputs(cfg, case):
    """The artifact files oracle_weights reads: the case's yaw table of stage 03b."""
    return [_oracle.table_path(cfg, case)]


def gates(cfg, case, skill_model, reset_seeds):
    """The yaw oracle's table (each prior alone per bin of the initial raw yaw, on gates.yaw_oracle_episodes
    episodes), saved for stage 04, and its row: composed by yaw, the best single priors beat the best of them."""
    env = make_env(case, cfg.env)
    _, row = _oracle.measure(cfg, case, skill_model, env)
    env.close()
    return [row]

