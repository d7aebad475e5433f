"""Stage 01: scripted-expert demonstrations of peg-in-hole for every shape.

For each shape, run the scripted expert (common/expert.py, with action noise) on the shape's
PegInHoleEnv until `demos.per_shape` episodes succeed; failed episodes are dropped and counted.
Writes, under artifacts_dir/demos/:
  <shape>.npz       obs, next_obs, actions, rewards, episode, step (per transition), lengths,
                    success, seeds (per kept episode); written atomically, so it exists only complete
  <shape>.json      attempts, failures and the settings the npz was made with; written after the
                    npz, it marks the shape complete (a rerun skips it unless a setting changed)
  <shape>.png       the shape's scene at the start of its first demo (peg above its hole)
  summary.csv       shape, demos, attempts, failed, success_rate, mean_length, max_length
                    (written last, and only once every shape is complete)
  config.yaml       the resolved config

  python 01_collect_demos.py [--profile smoke] [--shape square] [--force] [key=value ...]
"""
import json
import time

import matplotlib
import numpy as np
import pandas as pd
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm

from common import artifacts, config
from common.env import PegInHoleEnv
from common.expert import ScriptedExpert
from common.shapes import SHAPES

parser = config.make_parser(__doc__)
parser.add_argument("--force", action="store_true", help="recollect shapes that are already complete")
parser.add_argument("--shape", choices=SHAPES, default=None, help="collect only this shape")
args, cfg = config.from_cli(parser)
torch.set_num_threads(cfg.torch_threads)
artifacts.seed_everything(cfg.seed)
out = artifacts.stage_dir(cfg, "demos")
artifacts.save_config(cfg, out)
# What a shape's demos depend on (settings and simulation code): if any changed, a rerun recollects.
code = [__file__] + [f"{config.ROOT}/common/{f}.py" for f in ("shapes", "sim", "env", "expert")]
settings = {"seed": cfg.seed, "env": cfg.env.to_dict(), "demos": cfg.demos.to_dict()}
fingerprint = artifacts.fingerprint(settings, code)


def is_complete(shape):
    stats_path, npz_path = out / f"{shape}.json", out / f"{shape}.npz"
    if not (stats_path.exists() and npz_path.exists()):
        return False
    return json.loads(stats_path.read_text()).get("fingerprint") == fingerprint


def run_episode(env, expert, seed):
    """One expert episode; returns its transitions and whether it succeeded."""
    obs, _ = env.reset(seed=seed)
    expert.reset(np.random.default_rng([seed, 1]))
    rec = {k: [] for k in ("obs", "next_obs", "actions", "rewards")}
    done, info = False, {"success": False}
    while not done:
        action = expert.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        rec["obs"].append(obs)
        rec["next_obs"].append(next_obs)
        rec["actions"].append(action)
        rec["rewards"].append(reward)
        obs, done = next_obs, terminated or truncated
    return rec, bool(info["success"])


# ---- collect, shape by shape ----
requested = [args.shape] if args.shape else list(SHAPES)
todo = [s for s in requested if args.force or not is_complete(s)]
for shape in requested:
    if shape not in todo:
        print(f"[{shape}] complete, skipped (use --force to recollect)")
if todo:   # the summary stands for all shapes: it is rewritten at the end once they are complete
    (out / "summary.csv").unlink(missing_ok=True)
for shape in todo:
    env = PegInHoleEnv(shape, **cfg.env)
    expert = ScriptedExpert(env, cfg.demos)
    kept, seeds, attempts, failed = [], [], 0, 0
    start = time.time()
    bar = tqdm(total=cfg.demos.per_shape, desc=f"demos {shape}", unit="demo")
    while len(kept) < cfg.demos.per_shape and attempts < cfg.demos.max_attempts:
        seed = artifacts.derive_seed(cfg.seed, shape, attempts)  # per (master seed, shape, attempt)
        rec, success = run_episode(env, expert, seed)
        attempts += 1
        if success:
            kept.append(rec)
            seeds.append(seed)
            bar.update(1)
        else:
            failed += 1
        bar.set_postfix(failed=failed)
    bar.close()
    if len(kept) < cfg.demos.per_shape:
        artifacts.fail(f"[{shape}] only {len(kept)} of {cfg.demos.per_shape} demos succeeded in "
                       f"{attempts} attempts (demos.max_attempts); the expert is failing on this shape")

    # ---- picture of the scene at the start of the first demo ----
    env.reset(seed=seeds[0])
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.imshow(env.render())
    ax.set_title(f"{shape}: peg above its hole (demo 0)")
    ax.axis("off")
    artifacts.save_figure(out / f"{shape}.png", fig)
    plt.close(fig)
    env.close()

    # ---- one file per shape, in the shared format ----
    (out / f"{shape}.json").unlink(missing_ok=True)    # incomplete until the new npz is in place
    lengths = np.array([len(r["rewards"]) for r in kept], dtype=np.int32)
    cat = lambda key, dtype: np.concatenate([np.asarray(r[key], dtype=dtype) for r in kept])
    stats = {"shape": shape, "demos": len(kept), "attempts": attempts, "failed": failed,
             "success_rate": len(kept) / attempts, "mean_length": float(lengths.mean()),
             "max_length": int(lengths.max()), "seconds": round(time.time() - start, 1),
             "settings": settings, "fingerprint": fingerprint}
    artifacts.save_npz(
        out / f"{shape}.npz",
        obs=cat("obs", np.float32), next_obs=cat("next_obs", np.float32),
        actions=cat("actions", np.float32), rewards=cat("rewards", np.float32),
        episode=np.repeat(np.arange(len(kept), dtype=np.int32), lengths),
        step=np.concatenate([np.arange(n, dtype=np.int32) for n in lengths]),
        lengths=lengths, success=np.ones(len(kept), dtype=bool), seeds=np.array(seeds, dtype=np.int64))
    # The stats file is the shape's completion marker, so it is written after the npz.
    artifacts.write_text(out / f"{shape}.json", json.dumps(stats, indent=1))
    print(f"[{shape}] {len(kept)} demos, {failed} failed of {attempts} "
          f"({stats['success_rate']:.1%}), mean length {lengths.mean():.1f}, {stats['seconds']} s")

# ---- summary (last; only when every shape is complete, as make takes it for the whole stage) ----
rows = [json.loads((out / f"{s}.json").read_text()) for s in SHAPES if is_complete(s)]
table = pd.DataFrame(rows, columns=["shape", "demos", "attempts", "failed", "success_rate",
                                    "mean_length", "max_length"])
print(table.to_string(index=False))
missing = [s for s in SHAPES if not is_complete(s)]
if missing:
    print(f"summary.csv not written: shapes still to collect: {', '.join(missing)}")
else:
    artifacts.save_csv(out / "summary.csv", table)
    print(f"wrote {out / 'summary.csv'}")
