"""Learner health and weight accuracy of finished maze runs (issue 28: development runs, not a grid).

  python -m domains.maze.health artifacts_dir=DIR [--methods M ...] [--out FILE.csv]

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
The oracle never acts here: it is read to score the weights, as in stage 04's w_oracle_agreement.
"""
import argparse
import copy
from collections import Counter
from pathlib import Path

import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import numpy as np
import pandas as pd
import torch

import domains
from domains.maze import domain as maze
from domains.maze.expert import cell_of
from infra import artifacts, config
from infra.config import METHODS
from learners import nets, rollout, sac, weights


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
    """(success rate, [(obs, w)] at skill starts, [end cell of each failed episode]) on the fixed eval seeds."""
    act = recording(rollout.deterministic_actor(checkpoint, method, skill_model,
                                                domains.weighted_prior_rule(cfg, case, method)))
    successes, ends = [], []
    for reset_seed in artifacts.eval_reset_seeds(cfg.seed, cfg.rl.eval_episodes):
        successes.append(rollout.episode(env, act, reset_seed)["success"])
        if not successes[-1]:
            ends.append(env.last)
    return float(np.mean(successes)), act.starts, ends


def replay_weights(method, checkpoint, rule):
    """(obs [n, d], w [n, m], priors' mean and log std [n, m, nz]) of the replay buffer, w as the learner last used
    it."""
    data = checkpoint["buffer"]["data"]
    w = data["w"]
    if METHODS[method]["weights"] in weights.FRESH_RULES:
        w = rule.batch_weights(data)[0]
    return data["obs"], w, data["prior_mean"], data["prior_log_std"]


def run_health(cfg, case, method, run_dir, skill_model):
    checkpoint = rollout.load_checkpoint(run_dir / "checkpoint.pt")
    oracle = maze.oracle_weights(cfg, case)
    env = EndCell(domains.get("maze").make_env(case, cfg.env), cfg.env)
    success, starts, ends = evaluate(cfg, case, method, checkpoint, skill_model, env)
    success_star, _, _ = evaluate(cfg, case, method, zero_residual(checkpoint), skill_model, env)
    _, rule = domains.weighted_prior_rule(cfg, case, method)
    rule.load_state_dict(checkpoint["rule"])
    if hasattr(rule, "attach"):
        rule.attach(sac.twin_q_from_state(checkpoint["agent"]["critic"]), None)
    obs, w, p_mean, p_log_std = replay_weights(method, checkpoint, rule)
    agreement = lambda os, ws: float(np.mean([np.dot(wi, oracle(o)) for o, wi in zip(os, ws)]))
    stall = Counter(ends).most_common(1)[0][0] if ends else None
    alpha = float(checkpoint["agent"]["log_alpha"].exp())
    floor = alpha * sac.prior_floor(p_mean, p_log_std, torch.as_tensor(w)).numpy()
    in_stall = np.array([cell_of(o[:2].numpy(), cfg.env) == stall for o in obs])
    progress = pd.read_csv(run_dir / "progress.csv")
    warm = cfg.rl.warmup_episodes
    return {"case": case, "method": method, "seed": int(run_dir.name.removeprefix("seed")),
            "agreement_replay": agreement(obs.numpy(), w.numpy() if torch.is_tensor(w) else w),
            "agreement_eval": agreement(*zip(*starts)) if starts else np.nan,
            "success": success, "success_pi_star": success_star,
            "stall_cell": "" if stall is None else f"{stall}", "stall_share": ends.count(stall) / cfg.rl.eval_episodes,
            "value_floor_stall": float(floor[in_stall].mean()) if in_stall.any() else np.nan,
            "value_floor_free": float(floor[~in_stall].mean()),
            "kl_residual": float(progress["kl_weighted_prior"].tail(20).mean()),
            "agreement_early": float(progress["w_oracle_agreement"].iloc[warm:warm + 20].mean()),
            "agreement_late": float(progress["w_oracle_agreement"].tail(20).mean())}


class EndCell:
    """The maze env that remembers the cell of its last step (`last`); rollout.episode logs no extra info."""

    def __init__(self, env, env_cfg):
        self.env, self.env_cfg, self.EPISODE_INFO = env, env_cfg, ()

    def reset(self, **kw):
        return self.env.reset(**kw)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.last = cell_of(obs[:2], self.env_cfg)
        return obs, reward, terminated, truncated, info


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--methods", nargs="*", default=None, help="methods to read (default: every _wps row found)")
    parser.add_argument("--out", default=None, help="csv to write (default: print only)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = config.load(args.profile, ["domain=maze", *args.overrides], args.params)
    rows, skill_models = [], {}
    for run_dir in sorted((Path(cfg.artifacts_dir) / "rl").glob("*/*/seed*")):
        case, method = run_dir.parts[-3:-1]
        if (args.methods and method not in args.methods) or METHODS[method]["start"] != "weighted_prior":
            continue
        if not (run_dir / "summary.json").exists() or maze.oracle_weights(cfg, case) is None:
            continue
        path = rollout.skill_model_path(cfg, case, method)
        skill_models.setdefault(path, nets.load_skill_model(artifacts.require(path)))
        rows.append(run_health(cfg, case, method, run_dir, skill_models[path]))
        print({k: round(v, 3) if isinstance(v, float) else v for k, v in rows[-1].items()}, flush=True)
    table = pd.DataFrame(rows)
    if args.out:
        artifacts.save_csv(Path(args.out), table)
    print(table.groupby(["case", "method"]).mean(numeric_only=True).round(3).to_string())


if __name__ == "__main__":
    main()
