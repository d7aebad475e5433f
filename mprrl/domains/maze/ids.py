"""The maze's gymnasium ids, registered with a lazy entry point: gymnasium imports env.py (MuJoCo) only when an id
is made, so `import mprrl` registers them at the cost of reading params.yaml. The mazes are data (env.layouts), so
are their ids."""
import gymnasium as gym

from mprrl.domains.maze import schema
from mprrl.infra import config

ENV_ID = "mprrl/PointMaze-v0"


def env_config(overrides):
    """params.yaml's env section (default profile) with `overrides` applied, validated as a stage's config is:
    each key, then the family's geometry across them."""
    env_cfg = config.section_defaults("maze", "env", schema.SCHEMA, overrides)
    schema.check({"env": env_cfg})
    return env_cfg


def maze_ids(env_cfg):
    """{maze name: its gymnasium id}, e.g. "T" -> "mprrl/PointMazeT-v0"."""
    layouts = env_cfg["layouts"] if isinstance(env_cfg, dict) else env_cfg.layouts
    return {name: f"mprrl/PointMaze{name}-v0" for name in layouts}


def register_envs(env_cfg):
    """Register ENV_ID (task as keyword) and one id per maze, TimeLimit at env_cfg.episode_steps.

    The config is stored in the ids' kwargs (gymnasium.make deep-copies it); calling again replaces
    the ids, so a later call with params.yaml's env section wins.
    """
    steps = env_cfg["episode_steps"] if isinstance(env_cfg, dict) else env_cfg.episode_steps
    for env_id, kwargs in [(ENV_ID, {}), *((i, {"task": name}) for name, i in maze_ids(env_cfg).items())]:
        gym.registry.pop(env_id, None)
        gym.register(env_id, entry_point="mprrl.domains.maze.env:make_env", max_episode_steps=steps,
                     kwargs={"env_cfg": env_cfg, **kwargs})


def register_from_params():
    """The ids with params.yaml's maze env section (nothing if params.yaml is broken: a stage reports that)."""
    try:
        env_cfg = env_config({})
    except config.ConfigError:
        return
    register_envs(env_cfg)
