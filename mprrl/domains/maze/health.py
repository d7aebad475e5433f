"""Learner health and weight accuracy of finished maze runs (a development tool for runs, not a grid).

  python -m mprrl.domains.maze.health artifacts_dir=DIR [--methods M ...] [--out FILE.csv]

For every run under DIR/rl/<case>/<method>/seed<k> with its final checkpoint.pt, on a case with oracle weights:
  agreement_replay   G7 on the replay buffer: mean over its states s of sum_i w_i(s) oracle_i(s), w the weights the
                     learner trains with at the end (a rule of weights.FRESH_RULES: today's w(s); else those stored)
  agreement_eval     G7 on the final evaluation episodes (stage 04's fixed reset seeds, deterministic policy): the same
                     over the weights at each skill's start
  success, success_pi_star   final evaluation success of the trained policy and of pi* alone (its residual zeroed)
  stall_cell, stall_share    the cell where most failed evaluation episodes end, and their share of all episodes
  value_floor_stall, value_floor_free   alpha x c(s), the weighted KL's floor as the weighted_kl critic target charges
                     it (alpha the run's last), on replay states in the stall cell and elsewhere: what a critic that
                     carries c pays for being where the weights are sure (the goal pays 1, once)
  kl_residual        KL(pi || pi*), the mean of progress.csv's last 20 episodes
  agreement_early, agreement_late   progress.csv's w_oracle_agreement over the 20 episodes after warm-up and the last 20
The oracle never acts here: it is read to score the weights, as in stage 04's w_oracle_agreement. With --figures DIR:
  weights_along_<case>.png   per method (seed 0), its first evaluation episode's path, each skill's start coloured by
                             the weight on the oracle's prior there (the oracle's own row: 1 throughout)
  weight_map_<case>.png      per rule whose weights are a function of the state, that weight over the maze (the ball
                             at rest at each point), from the run's final state
"""
import copy
import sys
from collections import Counter
from pathlib import Path

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
from mprrl import methods
import numpy as np
import pandas as pd
import torch

from mprrl import domains
from mprrl.domains.maze import domain as maze
from mprrl.domains.maze.expert import cell_of
from mprrl.infra import artifacts, layout
from mprrl import config
from mprrl.methods import METHODS
from mprrl.learners import rollout, sac, weights

MAP_POINTS = 4  # weight_map: points per cell side


def zero_residual(checkpoint):
    """A copy of the checkpoint whose policy's residual MLP has its last layer at zero: pi = pi* exactly."""
    ckpt = copy.deepcopy(checkpoint)
    policy = ckpt["agent"]["policy"]
    last = [k for k in policy if k.endswith(".weight")][-1]
    policy[last].zero_()
    policy[last.removesuffix(".weight") + ".bias"].zero_()
    return ckpt


def recording(act):
    """act, wrapped to record (obs, the weights it acts with) at each skill's start."""
    starts = []

    def wrapped(obs, k):
        action = act(obs, k)
        if k == 0:
            starts.append((np.asarray(obs), np.array(act.track["w"])))
        return action
    wrapped.horizon, wrapped.reset, wrapped.starts = act.horizon, act.reset, starts
    return wrapped


def evaluate(cfg, case, method, checkpoint, skill_model, env):
    """(success rate, [(obs, w)] at skill starts, [end cell of each failed episode], the first episode's
    (path [n, 2], skill starts, success)) on the fixed evaluation seeds."""
    act = recording(rollout.deterministic_actor(checkpoint, methods.METHODS[method], skill_model,
                                                methods.weighted_prior_rule(cfg, case, method)))
    successes, ends, first = [], [], None
    for reset_seed in artifacts.eval_reset_seeds(cfg.seed, cfg.rl.eval_episodes):
        successes.append(rollout.episode(env, act, reset_seed)["success"])
        if not successes[-1]:
            ends.append(cell_of(env.points[-1], cfg.env))
        if first is None:  # the first episode's path and skill starts (weights_along)
            first = (np.array(env.points), list(act.starts), successes[-1])
    return float(np.mean(successes)), act.starts, ends, first


def run_health(cfg, case, method, run_dir, skill_model):
    checkpoint = loading.checkpoint(run_dir / layout.CHECKPOINT)
    oracle = maze.oracle_weights(cfg, case)
    env = Tracked(domains.get("maze").make_env(case, cfg.env))
    success, starts, ends, first = evaluate(cfg, case, method, checkpoint, skill_model, env)
    success_star = evaluate(cfg, case, method, zero_residual(checkpoint), skill_model, env)[0]
    rule = rollout.restore_rule(checkpoint, methods.method_rule(cfg, case, method)[1])
    fresh = METHODS[method].weights in weights.FRESH_RULES
    obs, w, p_mean, p_log_std = rollout.replay_weights(checkpoint, rule if fresh else None)
    agreement = lambda os, ws: float(np.mean([np.dot(wi, oracle(o)) for o, wi in zip(os, ws)]))
    stall = Counter(ends).most_common(1)[0][0] if ends else None
    alpha = float(checkpoint["agent"]["log_alpha"].exp())
    floor = alpha * sac.prior_floor(p_mean, p_log_std, torch.as_tensor(w)).numpy()
    in_stall = np.array([cell_of(o[:2].numpy(), cfg.env) == stall for o in obs])
    progress = pd.read_csv(run_dir / "progress.csv")
    if "w_oracle_agreement" not in progress:  # a run from before stage 04 logged it (gate G6's)
        progress["w_oracle_agreement"] = np.nan
    warm = cfg.rl.warmup_episodes
    return rule, first, {"case": case, "method": method, "seed": int(run_dir.name.removeprefix("seed")),
            "agreement_replay": agreement(obs.numpy(), w.numpy() if torch.is_tensor(w) else w),
            "agreement_eval": agreement(*zip(*starts)) if starts else np.nan,
            "success": success, "success_pi_star": success_star,
            "stall_cell": "" if stall is None else f"{stall}", "stall_share": ends.count(stall) / cfg.rl.eval_episodes,
            "value_floor_stall": float(floor[in_stall].mean()) if in_stall.any() else np.nan,
            "value_floor_free": float(floor[~in_stall].mean()),
            "kl_residual": float(progress["kl_weighted_prior"].tail(20).mean()),
            "agreement_early": float(progress["w_oracle_agreement"].iloc[warm:warm + 20].mean()),
            "agreement_late": float(progress["w_oracle_agreement"].tail(20).mean())}


class Tracked:
    """The maze env that keeps the ball's x, y since its last reset (`points`)."""

    def __init__(self, env):
        self.env, self.points, self.EPISODE_INFO = env, [], env.EPISODE_INFO

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.points = [obs[:2].copy()]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.points.append(obs[:2].copy())
        return obs, reward, terminated, truncated, info


# ---- figures ----
def weights_along(cfg, case, panels, out_dir):
    """weights_along_<case>.png: panels [(method, points [n, 2], skill starts [(obs, w)], success)]."""
    import matplotlib.pyplot as plt
    from mprrl.domains.maze.figures import PANEL, draw_maze, draw_path
    from mprrl.domains.maze.env import MazeEnv
    env, oracle = MazeEnv(case, cfg.env), maze.oracle_weights(cfg, case)
    cols = min(len(panels), 3)
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(PANEL * cols, 0.75 * PANEL * rows), layout="constrained",
                             squeeze=False)
    for ax, (method, points, starts, success) in zip(axes.flat, panels):
        on_oracle = np.array([np.dot(w, oracle(o)) for o, w in starts])
        draw_maze(ax, env, f"{method}: {'success' if success else 'no success'}, mean {on_oracle.mean():.2f}")
        draw_path(ax, points, success, color="0.4", linewidth=0.8)
        dots = ax.scatter(*np.array([o[:2] for o, _ in starts]).T, c=on_oracle, cmap="viridis", vmin=0, vmax=1,
                          s=16, zorder=6, edgecolors="black", linewidths=0.3)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    fig.colorbar(dots, ax=axes, fraction=0.02, pad=0.01, label="weight on the oracle's prior at the skill's start")
    fig.suptitle(f"{case}: each method's deterministic policy (seed 0, final checkpoint) on the first evaluation "
                 f"episode; a dot is a skill's start", fontsize=8)
    artifacts.save_figure(Path(out_dir) / f"weights_along_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    env.close()


def weight_map(cfg, case, rules, skill_model, out_dir):
    """weight_map_<case>.png: rules [(method, rule)] whose w is a function of s, the weight on the oracle's prior
    at rest at MAP_POINTS^2 points per cell."""
    import matplotlib.pyplot as plt
    from mprrl.domains.maze.figures import PANEL, draw_maze
    from mprrl.domains.maze.env import MazeEnv
    env, oracle, (n_rows, n_cols) = MazeEnv(case, cfg.env), maze.oracle_weights(cfg, case), cfg.env.grid_shape
    xs = np.linspace(-n_cols / 2, n_cols / 2, n_cols * MAP_POINTS, endpoint=False) + 0.5 / MAP_POINTS
    ys = np.linspace(n_rows / 2, -n_rows / 2, n_rows * MAP_POINTS, endpoint=False) - 0.5 / MAP_POINTS
    grid = np.array([[x, y, 0.0, 0.0] for y in ys for x in xs], dtype=np.float32)
    free = np.array([env.grid[r][c] == 0 for r, c in (cell_of(p[:2], cfg.env) for p in grid)])
    priors = [skill_model["priors"][p] for p in cfg.cases[case]]
    prior_mean = torch.stack([p(torch.as_tensor(grid))[0] for p in priors], 1)
    fig, axes = plt.subplots(1, len(rules), figsize=(PANEL * len(rules), 0.75 * PANEL), layout="constrained",
                             squeeze=False)
    for ax, (method, rule) in zip(axes.flat, rules):
        w = rule.weights_at(torch.as_tensor(grid), prior_mean).numpy()
        on_oracle = np.where(free, [np.dot(wi, oracle(o)) for wi, o in zip(w, grid)], np.nan)
        draw_maze(ax, env, method)
        image = ax.imshow(on_oracle.reshape(len(ys), len(xs)), extent=(-n_cols / 2, n_cols / 2, -n_rows / 2,
                          n_rows / 2), origin="upper", cmap="viridis", vmin=0, vmax=1, alpha=0.85, zorder=3)
    fig.colorbar(image, ax=axes, fraction=0.02, pad=0.01, label="w on the oracle's prior (ball at rest)")
    fig.suptitle(f"{case}: the learned w(s) at the end of each run (seed 0)", fontsize=8)
    artifacts.save_figure(Path(out_dir) / f"weight_map_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    env.close()


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--methods", nargs="*", default=None, help="methods to read (default: every _wps row found)")
    parser.add_argument("--out", default=None, help="csv to write (default: print only); g7.csv beside it")
    parser.add_argument("--figures", default=None, help="folder for weights_along_<case>.png, weight_map_<case>.png")
    args, cfg = config.from_cli(parser, [*sys.argv[1:], "domain=maze"])  # the maze's runs, whatever the profile
    torch.set_num_threads(1)
    rows, skill_models, panels, maps = [], {}, {}, {}
    for run_dir in sorted((Path(cfg.artifacts_dir) / "rl").glob("*/*/seed*")):
        case, method = run_dir.parts[-3:-1]
        if (args.methods and method not in args.methods) or METHODS[method].start != "weighted_prior":
            continue
        if not (run_dir / "summary.json").exists() or maze.oracle_weights(cfg, case) is None:
            continue
        path = methods.skill_model_path(cfg, case, method)
        skill_models.setdefault(path, loading.skill_model(artifacts.require(path)))
        rule, first, row = run_health(cfg, case, method, run_dir, skill_models[path])
        rows.append(row)
        if row["seed"] == 0:
            panels.setdefault(case, []).append((method, *first))
            if METHODS[method].weights in weights.FRESH_RULES:
                maps.setdefault(case, []).append((method, rule))
        print({k: round(v, 3) if isinstance(v, float) else v for k, v in rows[-1].items()}, flush=True)
    if not rows:
        raise SystemExit(f"no finished run with the weighted-prior start under {Path(cfg.artifacts_dir) / 'rl'} "
                         "(made by 04_train_mprrl.py domain=maze --method <row>_wps)")
    if args.figures:
        for case in panels:  # the privileged oracle's panel first: the others are read beside it
            order = sorted(panels[case], key=lambda p: (METHODS[p[0]].weights != "oracle", p[0]))
            weights_along(cfg, case, order, args.figures)
            if case in maps:
                weight_map(cfg, case, maps[case], skill_models[methods.skill_model_path(cfg, case, maps[case][0][0])],
                           args.figures)
    table = pd.DataFrame(rows)
    print(table.groupby(["case", "method"]).mean(numeric_only=True).round(3).to_string())
    gate = g7_table(table, cfg.gates.weight_agreement_min)
    print(gate.to_string(index=False))
    if args.out:
        artifacts.save_csv(Path(args.out), table)
        artifacts.save_csv(Path(args.out).with_name("g7.csv"), gate)


def g7_table(table, bar):
    """Gate G7 per method: the mean over seeds of each case's agreement on replay and evaluation states, and whether
    the rule is admitted to the v4 grid (gates.weight_agreement_min: every one of them at least `bar`)."""
    means = table.groupby(["method", "case"])[["agreement_replay", "agreement_eval"]].mean().unstack("case")
    means.columns = [f"{kind.removeprefix('agreement_')}_{case}" for kind, case in means.columns]
    means["seeds"] = table.groupby("method")["seed"].nunique()
    means["admitted"] = (means.drop(columns="seeds") >= bar).all(axis=1)
    return means.round(3).reset_index()


if __name__ == "__main__":
    main()
