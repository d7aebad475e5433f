"""Peer curve: Stable-Baselines3's SAC, with its published defaults, on the registered environment.

Trains SB3 SAC("MlpPolicy") with every hyperparameter at SB3's default (lr 3e-4 for actor, critic
and entropy coefficient; buffer 1e6; learning_starts 100 uniform random steps; batch 256; tau 0.005;
gamma 0.99; one update per env step; ent_coef "auto" from 1.0; target entropy -8; [256, 256] MLPs)
on gymnasium.make("mprrl/PegInHole-v0", shape=<case>, scaled_obs=True) with the run's env settings,
for rl.episodes training episodes, the kit's flat `sac` budget. As in stage 04, training episode e
starts from reset seed derive_seed(seed, k, e), and after every rl.eval_period episodes (and the
last) the deterministic policy is evaluated on artifacts.eval_reset_seeds(seed, rl.eval_episodes).

Writes artifacts_dir/peer/<case>/sb3_sac/seed<k>/ in stage 04's format: progress.csv (one row per
training episode: episode, env_steps, return, success, insertion_depth, w_<prior> (empty), alpha
= SB3's entropy coefficient, kl (empty)), eval.csv (episode, env_steps, eval_success_rate,
eval_return), config.yaml, model.zip (SB3's save of the final model) and summary.json last. Every
file is written atomically; a run with summary.json and the same settings and code is skipped
(--force reruns it), an unfinished run starts again from scratch (SB3's 1e6-transition replay
buffer is too large to checkpoint). Stage 05 draws these runs beside the kit's `sac`.

  python bench/peer_sb3.py --case hexagon --seed 0        # make peer: every seed of rl.seeds, both cores
"""
import io
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mprrl import infra  # noqa: F401, E402  (first: pins the CPU numerics before numpy and torch load)
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import torch  # noqa: E402

from mprrl import domains  # noqa: E402
from mprrl import config  # noqa: E402
from mprrl.infra import artifacts  # noqa: E402
from mprrl.domains.peg.env import ENV_ID  # noqa: E402  (importing domains.peg.env registers the ids)

try:
    import stable_baselines3
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError:
    sys.exit("error: stable-baselines3 is not installed: pip install -r bench/requirements-bench.txt "
             "(make peer installs it)")

METHOD = "sb3_sac"
EVAL_COLUMNS = ["episode", "env_steps", "eval_success_rate", "eval_return"]


class KitResets(gym.Wrapper):
    """Training episode e starts from reset seed derive_seed(seed, k, e), as stage 04's do (SB3's own
    resets pass no seed after the first)."""

    def __init__(self, env, seed, k):
        super().__init__(env)
        self.master_seed, self.k, self.episode = seed, k, 0

    def reset(self, *, seed=None, options=None):
        self.episode += 1
        seed = artifacts.derive_seed(self.master_seed, self.k, self.episode - 1)
        return self.env.reset(seed=seed, options=options)


def make_env(cfg, case):
    """The registered env with the scaled observation and the run's env settings; the TimeLimit
    wrapper at the same episode_steps as the env's own truncation."""
    return gym.make(ENV_ID, shape=case, scaled_obs=True, max_episode_steps=cfg.env.episode_steps, **cfg.env)


def evaluate(cfg, model, env):
    """Deterministic policy on the kit's evaluation reset seeds: (success rate, mean return)."""
    successes, returns = [], []
    for reset_seed in artifacts.eval_reset_seeds(cfg.seed, cfg.rl.eval_episodes):
        obs, info = env.reset(seed=reset_seed)
        ep_return, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            ep_return, done = ep_return + float(reward), terminated or truncated
        successes.append(bool(info["success"]))
        returns.append(ep_return)
    return float(np.mean(successes)), float(np.mean(returns))


class KitTables(BaseCallback):
    """Stage 04's per-episode rows and evaluations from SB3's training loop; stops after rl.episodes."""

    def __init__(self, cfg, case, run_dir, eval_env):
        super().__init__()
        self.cfg, self.case, self.run_dir, self.eval_env = cfg, case, run_dir, eval_env
        self.progress, self.evals, self.ep_return = [], [], 0.0

    def _on_step(self):
        r = self.cfg.rl
        self.ep_return += float(self.locals["rewards"][0])
        if not self.locals["dones"][0]:
            return True
        info, e = self.locals["infos"][0], len(self.progress)
        row = {"episode": e, "env_steps": self.num_timesteps, "return": self.ep_return,
               "success": int(info["success"]), "insertion_depth": float(info["insertion_depth"])}
        row.update({f"w_{s}": math.nan for s in self.cfg.cases[self.case]})
        row["alpha"], row["kl"] = float(self.model.log_ent_coef.detach().exp()), math.nan
        self.progress.append(row)
        self.ep_return = 0.0
        if (e + 1) % r.eval_period == 0 or e + 1 == r.episodes:
            sr, ret = evaluate(self.cfg, self.model, self.eval_env)
            self.evals.append({"episode": e, "env_steps": self.num_timesteps, "eval_success_rate": sr,
                               "eval_return": ret})
            self.write_tables()
            recent = np.mean([p["success"] for p in self.progress[-20:]])
            print(f"[{self.case}/{METHOD}/{self.run_dir.name}] episode {e + 1}/{r.episodes}, {self.num_timesteps} "
                  f"env steps: train success (last 20) {recent:.2f}, eval success {sr:.2f}, return {ret:.1f}",
                  flush=True)
        return e + 1 < r.episodes

    def write_tables(self):
        artifacts.save_csv(self.run_dir / "progress.csv", pd.DataFrame(self.progress), checked=True)
        artifacts.save_csv(self.run_dir / "eval.csv", pd.DataFrame(self.evals, columns=EVAL_COLUMNS), checked=True)


def train_run(cfg, case, k, force=False):
    run_dir = Path(cfg.artifacts_dir) / "peer" / case / METHOD / f"seed{k}"
    settings = {"seed": cfg.seed, "case": case, "k": k, "env": cfg.env.to_dict(),
                "rl": {key: cfg.rl[key] for key in ("episodes", "eval_period", "eval_episodes")},
                "stable_baselines3": stable_baselines3.__version__}
    code = [__file__] + domains.get("peg").CODE["env"]  # the registered env's code, as the domain lists it
    stamp = artifacts.fingerprint(settings, code)
    summary_path = run_dir / "summary.json"
    if summary_path.exists():
        if not force and artifacts.is_up_to_date(run_dir, stamp):
            print(f"[{case}/{METHOD}/seed{k}] complete and up to date; skipped (--force to rerun)")
            return json.loads(summary_path.read_text())
        summary_path.unlink()  # rerun from scratch: no stale target meanwhile
    artifacts.save_config(cfg, run_dir)

    env, eval_env = KitResets(make_env(cfg, case), cfg.seed, k), make_env(cfg, case)
    model = SAC("MlpPolicy", env, seed=artifacts.derive_seed(cfg.seed, k), verbose=0)  # SB3's defaults
    tables = KitTables(cfg, case, run_dir, eval_env)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.rl.episodes * cfg.env.episode_steps + 1, callback=tables)
    wall = time.perf_counter() - t0
    env.close()
    eval_env.close()
    if len(tables.progress) != cfg.rl.episodes:  # SB3 stopped before the episode budget: a bug here
        artifacts.fail(f"SB3 stopped after {len(tables.progress)} of {cfg.rl.episodes} episodes")

    buf = io.BytesIO()
    model.save(buf)
    artifacts.write_checked(run_dir / "model.zip", buf.getvalue())
    hyperparameters = {name: str(getattr(model, name)) for name in (
        "learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq",
        "gradient_steps", "ent_coef", "target_entropy")} | {"net_arch": str(model.policy.net_arch)}
    return artifacts.finish_run(run_dir, stamp, (case, METHOD, k), pd.DataFrame(tables.progress), tables.evals,
                                wall, stable_baselines3=stable_baselines3.__version__,
                                sb3_hyperparameters=hyperparameters)


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--case", default="hexagon", help="target shape of the case (a key of `cases`)")
    parser.add_argument("--seed", default="all", help="seed index k (0..rl.seeds-1), or all")
    parser.add_argument("--force", action="store_true", help="rerun complete runs from scratch")
    args, cfg = config.from_cli(parser)
    if args.case not in cfg.cases:
        artifacts.fail(f"--case {args.case}: not a case of params.yaml (cases: {', '.join(cfg.cases)})")
    if args.seed != "all" and not args.seed.isdigit():
        artifacts.fail(f"--seed {args.seed}: expected a seed index 0, 1, ... or all")
    torch.set_num_threads(cfg.torch_threads)
    for k in range(cfg.rl.seeds) if args.seed == "all" else [int(args.seed)]:
        train_run(cfg, args.case, k, force=args.force)


if __name__ == "__main__":
    main()
