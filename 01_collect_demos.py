"""Stage 01: scripted-expert demonstrations of every task of the domain (peg tasks, maze layouts).

For each task, run the domain's scripted expert (with action noise) on the task's env, from the
domain's demo starts, until `demos.per_task` episodes succeed; failed episodes are dropped and
counted. Then, for the dynamics discriminator, `demos.probe_episodes` episodes of the domain's shared
probe policy per task, from the SAME reset seeds for every task, all kept (probe_<task>.npz / .json,
same format; success is recorded, not required). Writes, under artifacts_dir/demos/:
  <task>.npz        obs, next_obs, actions, rewards, episode, step (per transition), lengths,
                    success, seeds (per kept episode); written atomically, so it exists only complete
  <task>.json       attempts, failures and the settings the npz was made with; written after the
                    npz, it marks the task complete (a rerun skips it unless a setting changed, or
                    either file does not match its digest <file>.sha256: then it is recollected)
  <task>.png        the task's scene at the start of its first demo
  summary.csv       task, kind, demos, attempts, failed, success_rate, mean_length, max_length
                    (written last, and only once every task is complete)
  config.yaml       the resolved config

  python 01_collect_demos.py [--profile smoke] [--task square] [--force] [key=value ...]
"""
import json
import time

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import config

if __name__ == "__main__":
    config.check_cli()  # a bad setting exits 2 here, in about a second, before torch and the simulators load

import matplotlib
import numpy as np
import pandas as pd
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm

from mprrl import domains
from mprrl.infra import artifacts

MADE_FROM = ("env", "demos")  # the settings a task's demos depend on, kept in config.yaml


def parse_args(argv=None):
    parser = config.make_parser(__doc__)
    parser.add_argument("--force", action="store_true", help="recollect tasks that are already complete")
    parser.add_argument("--task", default=None, help="collect only this task (a peg task, a maze)")
    return config.from_cli(parser, argv)


def demos_fingerprint(cfg, domain):
    """(settings, fingerprint) of what a task's demos depend on (settings and simulation code): if any changed, a
    rerun recollects."""
    code = [__file__] + domain.CODE["env"] + domain.CODE["expert"]
    settings = {"seed": cfg.seed, "env": cfg.env.to_dict(), "demos": cfg.demos.to_dict()}
    return settings, artifacts.fingerprint(settings, code)


def is_complete(out, name, stamp):
    """The task's npz and stats json match their digests, and the json was made with these settings and code."""
    stats_path, npz_path = out / f"{name}.json", out / f"{name}.npz"
    if not (artifacts.is_intact(stats_path) and artifacts.is_intact(npz_path)):
        return False
    return json.loads(stats_path.read_text()).get("fingerprint") == stamp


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


def collect(cfg, domain, task, probe):
    """(kept episodes, their seeds, attempts, failures, the env) of the expert (probe=False) or the probe."""
    env = domain.make_env(task, cfg.env, starts="probe" if probe else "demos")
    expert = domain.make_expert(env, cfg.demos, probe=probe)
    wanted = cfg.demos.probe_episodes if probe else cfg.demos.per_task
    kept, seeds, attempts, failed = [], [], 0, 0
    bar = tqdm(total=wanted, desc=f"{'probes' if probe else 'demos'} {task}", unit="ep")
    while len(kept) < wanted and (probe or attempts < cfg.demos.max_attempts):
        # demos: per (master seed, task, attempt); probes: one seed list shared by every task
        seed = artifacts.derive_seed(cfg.seed, "probe" if probe else task, attempts)
        rec, success = run_episode(env, expert, seed)
        attempts += 1
        failed += not success
        if success or probe:
            kept.append(rec | {"success": success})
            seeds.append(seed)
            bar.update(1)
        bar.set_postfix(failed=failed)
    bar.close()
    if len(kept) < wanted:
        artifacts.fail(f"[{task}] only {len(kept)} of {wanted} demos succeeded in "
                       f"{attempts} attempts (demos.max_attempts); the expert is failing on this task")
    return kept, seeds, attempts, failed, env


def save_start_picture(env, task, seed, out):
    """The scene at the start of the task's first demo."""
    env.reset(seed=seed)
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.imshow(env.render())
    ax.set_title(f"{task}: the start of demo 0")
    ax.axis("off")
    artifacts.save_figure(out / f"{task}.png", fig)
    plt.close(fig)


def save_episodes(out, name, task, found, seconds, settings, stamp):
    """One npz per task and kind in the shared format, then its stats json (the completion marker)."""
    kept, seeds, attempts, failed = found
    artifacts.remove_checked(out / f"{name}.json")    # incomplete until the new npz is in place
    lengths = np.array([len(r["rewards"]) for r in kept], dtype=np.int32)
    cat = lambda key, dtype: np.concatenate([np.asarray(r[key], dtype=dtype) for r in kept])
    stats = {"task": task, "demos": len(kept), "attempts": attempts, "failed": failed,
             "success_rate": (attempts - failed) / attempts, "mean_length": float(lengths.mean()),
             "max_length": int(lengths.max()), "seconds": round(seconds, 1),
             "settings": settings, "fingerprint": stamp}
    artifacts.save_npz(
        out / f"{name}.npz",
        obs=cat("obs", np.float32), next_obs=cat("next_obs", np.float32),
        actions=cat("actions", np.float32), rewards=cat("rewards", np.float32),
        episode=np.repeat(np.arange(len(kept), dtype=np.int32), lengths),
        step=np.concatenate([np.arange(n, dtype=np.int32) for n in lengths]),
        lengths=lengths, success=np.array([r["success"] for r in kept], dtype=bool),
        seeds=np.array(seeds, dtype=np.int64))
    artifacts.save_json(out / f"{name}.json", stats, indent=1)
    if name == task:
        what = (f"{len(kept)} demos kept of {attempts} expert episodes ({failed} failed, "
                f"{stats['success_rate']:.1%} success)")
    else:  # the probe's episodes are all kept: data for the dynamics discriminator, not attempts at the task
        what = f"{len(kept)} probe episodes, all kept ({attempts - failed} reached the goal; not required)"
    print(f"[{name}] {what}, mean length {lengths.mean():.1f}, {stats['seconds']} s")


def write_summary(out, tasks, stamp):
    """summary.csv, last and only when every task is complete, as make takes it for the whole stage."""
    names = [n for s in tasks for n in (s, f"probe_{s}")]
    rows = [artifacts.read_json(out / f"{n}.json") | {"kind": "probe" if n.startswith("probe_") else "demos"}
            for n in names if is_complete(out, n, stamp)]
    table = pd.DataFrame(rows, columns=["task", "kind", "demos", "attempts", "failed", "success_rate",
                                        "mean_length", "max_length"])
    print(table.to_string(index=False))
    missing = [n for n in names if not is_complete(out, n, stamp)]
    if missing:
        print(f"summary.csv not written: tasks still to collect: {', '.join(missing)}")
    else:
        artifacts.save_csv(out / "summary.csv", table)
        print(f"wrote {out / 'summary.csv'}")


def main(cfg, args):
    domain, tasks = domains.get(cfg.domain), domains.tasks(cfg)
    if args.task is not None and args.task not in tasks:
        artifacts.fail(f"--task {args.task}: not a task of domain {cfg.domain} (tasks: {', '.join(tasks)})")
    torch.set_num_threads(cfg.torch_threads)
    artifacts.seed_everything(cfg.seed)
    out = artifacts.stage_dir(cfg, "demos")
    artifacts.save_config(cfg, out, sections=MADE_FROM)
    settings, stamp = demos_fingerprint(cfg, domain)

    # collect, task by task: the expert's demos, then the shared probe's episodes
    requested = [args.task] if args.task else list(tasks)
    jobs = [(name, task, probe) for task in requested for name, probe in ((task, False), (f"probe_{task}", True))]
    todo = [job for job in jobs if args.force or not is_complete(out, job[0], stamp)]
    for name, _, _ in jobs:
        if not any(name == t[0] for t in todo):
            print(f"[{name}] complete, skipped (use --force to recollect)")
    if todo:   # the summary stands for all tasks: it is rewritten at the end once they are complete
        (out / "summary.csv").unlink(missing_ok=True)
    for name, task, probe in todo:
        start = time.time()
        *found, env = collect(cfg, domain, task, probe)
        if not probe:
            save_start_picture(env, task, found[1][0], out)
        env.close()
        save_episodes(out, name, task, found, time.time() - start, settings, stamp)
    write_summary(out, tasks, stamp)


if __name__ == "__main__":
    args, cfg = parse_args()
    main(cfg, args)
