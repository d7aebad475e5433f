"""Reading the demos of stage 01 for stages 02 and 03: the per-task split by episode, transitions,
and H-step action windows. Both stages use the same split, so held-out episodes are the same.
"""
from pathlib import Path

import numpy as np


def demo_path(cfg, name):
    """A task's demos (name = the task) or its probe episodes (name = probe_<task>)."""
    return Path(cfg.artifacts_dir) / "demos" / f"{name}.npz"


def split_episodes(demo, held_out_fraction, seed, task, tasks):
    """(train, held_out) episode ids of one task's demos, a random split by episode.

    The permutation is seeded by (seed, the task's index in the domain's `tasks`) only, so a task's
    split is the same in every case and every stage, and does not depend on which others are loaded.
    """
    episodes = np.arange(len(demo["lengths"]))
    if len(episodes) < 2:
        raise ValueError(f"{task}: {len(episodes)} demo episode(s); need at least 2 to hold one out "
                         "(demos.per_task)")
    n_held = min(max(1, round(held_out_fraction * len(episodes))), len(episodes) - 1)
    perm = np.random.default_rng([seed, list(tasks).index(task)]).permutation(episodes)
    return np.sort(perm[n_held:]), np.sort(perm[:n_held])


def transitions(demo, episodes):
    """(obs, actions, next_obs) of the rows belonging to `episodes`, in file order."""
    rows = np.isin(demo["episode"], episodes)
    return demo["obs"][rows], demo["actions"][rows], demo["next_obs"][rows]


def episode_rows(demo, episode):
    """Row indices of one episode, in step order."""
    rows = np.flatnonzero(demo["episode"] == episode)
    return rows[np.argsort(demo["step"][rows], kind="stable")]


def action_windows(demo, episodes, horizon):
    """Every window of `horizon` consecutive actions inside one episode of `episodes`.

    Windows never cross an episode's end and are not padded: an episode of length L gives the
    L - H + 1 windows starting at t = 0..L-H (the final push-in is the last window's tail; episodes
    shorter than H give none). Returns (obs at the window's first step [W, obs_dim],
    actions [W, H, act_dim]).
    """
    start_obs, windows = [], []
    for e in episodes:
        rows = episode_rows(demo, e)
        n = len(rows) - horizon + 1
        if n <= 0:
            continue
        idx = rows[np.arange(n)[:, None] + np.arange(horizon)[None, :]]  # [n, H]
        start_obs.append(demo["obs"][rows[:n]])
        windows.append(demo["actions"][idx])
    obs_dim, act_dim = demo["obs"].shape[1], demo["actions"].shape[1]
    if not windows:
        return np.zeros((0, obs_dim), np.float32), np.zeros((0, horizon, act_dim), np.float32)
    return np.concatenate(start_obs), np.concatenate(windows)


def window_states(demo, episodes, horizon):
    """The observations [W, H, obs_dim] at every step of action_windows' windows, in its order (the closed-loop
    decoder's inputs)."""
    states = []
    for e in episodes:
        rows = episode_rows(demo, e)
        n = len(rows) - horizon + 1
        if n > 0:
            states.append(demo["obs"][rows[np.arange(n)[:, None] + np.arange(horizon)[None, :]]])
    if not states:
        return np.zeros((0, horizon, demo["obs"].shape[1]), np.float32)
    return np.concatenate(states)


def window_ids(demo, episodes, horizon):
    """(episode [W], step [W]) of action_windows' windows, in its order: where each window starts."""
    ids = []
    for e in episodes:
        rows = episode_rows(demo, e)
        n = len(rows) - horizon + 1
        if n > 0:
            ids.append(np.stack([demo["episode"][rows[:n]], demo["step"][rows[:n]]], 1))
    if not ids:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ids = np.concatenate(ids).astype(np.int64)
    return ids[:, 0], ids[:, 1]
