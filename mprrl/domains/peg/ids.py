"""The peg's gymnasium ids, registered with a lazy entry point: gymnasium imports env.py (PyBullet) only when an
id is made, so `import mprrl` registers them at the cost of reading params.yaml."""
import gymnasium as gym

from mprrl.domains.peg import schema
from mprrl.domains.peg.shapes import SHAPES
from mprrl.infra import config

ENV_ID = "mprrl/PegInHole-v0"
SHAPE_IDS = {s: f"mprrl/PegInHole{s.capitalize()}-v0" for s in SHAPES}


def env_config(overrides):
    """params.yaml's env section (default profile) with `overrides` applied and validated."""
    return config.section_defaults("peg", "env", schema.SCHEMA, overrides)


def register_envs():
    """Register ENV_ID and SHAPE_IDS with gymnasium (once), TimeLimit at params.yaml's episode_steps."""
    try:
        steps = env_config({}).episode_steps
    except config.ConfigError:  # a broken params.yaml: the stage reports it (exit 2), not this import
        steps = None
    for env_id, kwargs in [(ENV_ID, {}), *((i, {"shape": s}) for s, i in SHAPE_IDS.items())]:
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="mprrl.domains.peg.env:make_env", max_episode_steps=steps,
                         kwargs=kwargs)
