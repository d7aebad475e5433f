"""The maze family's checks with scripted experts, no learning (rows of stage 03b's gate table, domain.gates).

For each maze: its own expert from task starts (G1's scripted part), with episode lengths, the
velocity std (the observation's velocity scale) and the time per env step. For each case: each
prior maze's expert alone in the target, the uniform average of the priors' experts (noiseless
actions averaged, then one noise draw of std demos.action_noise), and the region switch (one prior's
expert west of switch_column, another's from it on). Episode i resets with seed i and draws its
noise from numpy's default_rng(i), so every policy sees the same starts.
"""
import time
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import numpy as np

from mprrl.domains.maze import expert as ex
from mprrl.domains.maze.env import MazeEnv, as_cfg

def run_episodes(env, agent, episodes):
    """Success count, episode lengths, velocities seen and seconds spent in env.step."""
    wins, lengths, vels, step_s = 0, [], [], 0.0
    for i in range(episodes):
        obs, info = env.reset(seed=i)
        agent.reset(np.random.default_rng(i))
        done = False
        while not done:
            a = agent.act(obs)
            t = time.perf_counter()
            obs, _, term, trunc, info = env.step(a)
            step_s += time.perf_counter() - t
            vels.append(obs[2:4])
            done = term or trunc
        wins += info["success"]
        lengths.append(env.t)
    return wins, np.array(lengths), np.array(vels), step_s


def row(check, case, maze, policy, episodes, result):
    wins, lengths, vels, step_s = result
    return {"check": check, "case": case, "maze": maze, "policy": policy, "success": int(wins),
            "episodes": episodes, "len_mean": float(lengths.mean()), "len_max": int(lengths.max()),
            "vx_std": float(vels[:, 0].std()), "vy_std": float(vels[:, 1].std()),
            "step_us": 1e6 * step_s / len(vels)}


def scripted_checks(env_cfg, demos_cfg, episodes, expert_episodes, cases, switch_column):
    """Rows (dicts) of every scripted check. cases: {target: {"priors": [...], "switch": [west, east]}}."""
    env_cfg, demos_cfg = as_cfg(env_cfg), as_cfg(demos_cfg)
    rows = []
    for maze in env_cfg.layouts:
        env = MazeEnv(maze, env_cfg)
        rows.append(row("own expert", "-", maze, maze, expert_episodes,
                        run_episodes(env, ex.MazeExpert(env, demos_cfg), expert_episodes)))
    for target, spec in cases.items():
        env = MazeEnv(target, env_cfg)
        for prior in spec["priors"]:
            rows.append(row("single prior", target, target, prior, episodes,
                            run_episodes(env, ex.layout_expert(env, prior, demos_cfg), episodes)))
        rows.append(row("uniform average", target, target, "+".join(spec["priors"]), episodes,
                        run_episodes(env, ex.average_expert(env, spec["priors"], demos_cfg), episodes)))
        west, east = spec["switch"]
        agent = ex.switched_expert(env, west, east, switch_column, demos_cfg)
        rows.append(row("region switch", target, target, f"{west}|col{switch_column}|{east}", episodes,
                        run_episodes(env, agent, episodes)))
    return rows


def format_rows(rows):
    head = f"{'check':16} {'case':4} {'maze':4} {'policy':12} {'success':>9} {'len mean':>8} {'max':>4} " \
           f"{'vx std':>6} {'vy std':>6} {'us/step':>7}"
    lines = [head] + [f"{r['check']:16} {r['case']:4} {r['maze']:4} {r['policy']:12} "
                      f"{r['success']:>4}/{r['episodes']:<4} {r['len_mean']:8.1f} {r['len_max']:4d} "
                      f"{r['vx_std']:6.2f} {r['vy_std']:6.2f} {r['step_us']:7.0f}" for r in rows]
    return "\n".join(lines)

