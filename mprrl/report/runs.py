"""Reading stage 04's runs: from the run store where a run is stored, else from artifacts_dir; the peer's runs;
the best seed of a method."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import sys
from pathlib import Path
from typing import NamedTuple

import pandas as pd

from mprrl.infra import artifacts, layout, run_store
from mprrl.learners import rollout


PEER = "sb3_sac"  # bench/peer_sb3.py: Stable-Baselines3's SAC with its defaults, the kit's `sac` beside it


class Run(NamedTuple):
    """One complete run: its seed, folder (where its checkpoint.pt is, if it has one), stage 04's progress.csv
    (sorted by episode) and eval.csv, and its provenance.json and folder where it is in the run store (else None)."""
    seed: int
    dir: Path
    progress: pd.DataFrame
    evals: pd.DataFrame
    provenance: dict | None = None
    store_dir: Path | None = None

    def acting_checkpoint(self):
        """What rebuilds the run's actor: its checkpoint.pt where artifacts_dir holds it, else the run store's
        policy.pt (mprrl/infra/run_store.py: the policy and the rule's state, in the checkpoint's layout), else None."""
        if (self.dir / layout.CHECKPOINT).exists():
            return loading.checkpoint(self.dir / layout.CHECKPOINT)
        return None if self.provenance is None else run_store.load_policy(self.store_dir, self.provenance)


def load_runs(cfg):
    """runs[(case, method)] = [Run, ...] of the complete runs (and the peer's, where `make peer` ran), and
    warnings naming the configured runs that are missing or incomplete (exits if there is no run at all).
    A run is read from the run store (results_dir/runs, mprrl/infra/run_store.py) where it is stored, else from
    artifacts_dir/rl; its checkpoint.pt (videos, domain figures) is used only where artifacts_dir holds the
    same run as the store."""
    rl_dir, n_seeds = Path(cfg.artifacts_dir) / "rl", cfg.rl.seeds
    runs, warnings = {}, []
    for case in cfg.cases:
        for method in cfg.rl.methods:
            runs[case, method] = []
            for seed in range(n_seeds):
                run = find_run(cfg, case, method, seed, rl_dir / case / method / f"seed{seed}")
                if isinstance(run, str):
                    warnings.append(f"{case}/{method}/seed{seed}: {run}")
                    continue
                if (run.dir / layout.CHECKPOINT).exists():  # read later (videos, domain figures)
                    loading.checkpoint(run.dir / layout.CHECKPOINT, verify_only=True)
                runs[case, method].append(run)
    if not any(runs.values()):
        artifacts.fail(f"no complete RL run under {rl_dir} nor in the run store {run_store.root(cfg)} (no "
                       f"summary.json for any configured case/method/seed); they are made by "
                       f"{artifacts.MADE_BY['rl']}; run that first (with the same --profile and artifacts_dir).")
    if warnings:
        print(f"\nWARNING: {len(warnings)} of {len(cfg.cases) * len(cfg.rl.methods) * n_seeds} configured "
              f"runs are not complete and are left out of the curves and table:", file=sys.stderr)
        for w in warnings:
            print(f"  - {w}", file=sys.stderr)
    runs.update(peer_runs(cfg))
    return runs, warnings


def find_run(cfg, case, method, seed, art_dir):
    """The run's Run, from the store if it holds it (its files checked against their digests: a bad one stops
    the stage), else from art_dir; or why there is none ("missing", "incomplete ...")."""
    try:
        found = run_store.stored(cfg, case, method, seed)
    except run_store.CorruptStoredRun as e:
        artifacts.fail(f"{e}; it is made by {artifacts.MADE_BY['rl']}: remake it with `python 04_train_mprrl.py "
                       f"--profile {cfg.profile} --case {case} --method {method} --seed {seed}` (which stores "
                       f"artifacts_dir's copy again, or reruns the run), or `git checkout -- "
                       f"{run_store.run_dir(cfg, case, method, seed)}`")
    in_artifacts = (art_dir / "summary.json").exists()
    if found is None:
        if not in_artifacts:
            return "incomplete (no summary.json)" if art_dir.exists() else "missing"
        return read_run(seed, art_dir)
    folder, record = found
    same = in_artifacts and (art_dir / "summary.json").read_bytes() == (folder / "summary.json").read_bytes()
    if in_artifacts and not same:
        print(f"WARNING: {art_dir} is another run than the store's {folder}: the store's tables are used, "
              f"not its checkpoint.pt", file=sys.stderr)
    return read_run(seed, folder, art_dir if same else folder, record)


def read_run(seed, tables_dir, run_dir=None, provenance=None):
    """A Run of the tables in tables_dir; run_dir is where its checkpoint.pt would be (default: tables_dir);
    provenance: the run store's record, if tables_dir is the stored run's folder."""
    # a stored run's files were checked against its provenance's digests (run_store.stored); an artifacts run's
    # against the .sha256 beside each
    read = pd.read_csv if provenance is not None else artifacts.read_csv
    progress, evals = (read(tables_dir / name) for name in ("progress.csv", "eval.csv"))
    return Run(seed, Path(run_dir or tables_dir), progress.sort_values("episode"), evals, provenance,
               Path(tables_dir) if provenance is not None else None)


def peer_runs(cfg):
    """{(case, "sb3_sac"): [Run]} of the complete peer runs (bench/peer_sb3.py, `make peer`):
    artifacts_dir/peer/<case>/sb3_sac/seed<k>/ with summary.json, stage 04's tables (or their copies in the
    run store)."""
    found = {}
    for case in cfg.cases:
        seed_runs = [find_run(cfg, case, PEER, k, Path(cfg.artifacts_dir) / "peer" / case / PEER / f"seed{k}")
                     for k in range(cfg.rl.seeds)]
        seed_runs = [r for r in seed_runs if not isinstance(r, str)]
        if seed_runs:
            found[case, PEER] = seed_runs
    return found


def methods_of(cfg, case, runs):
    """The configured methods, and the peer where it ran on this case."""
    return list(cfg.rl.methods) + ([PEER] if (case, PEER) in runs else [])


def best_seed(seed_runs):
    """The evaluated run with the best last evaluation (success rate, then return); ties: the lowest seed."""
    evaluated = [r for r in seed_runs if len(r.evals)]
    last_eval = lambda r: (-r.evals["eval_success_rate"].iloc[-1], -r.evals["eval_return"].iloc[-1], r.seed)
    return min(evaluated, key=last_eval) if evaluated else None
