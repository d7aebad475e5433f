"""Which single prior transfers at which initial yaw: the measurement behind a privileged peg oracle.

  python -m mprrl.domains.peg.yaw_oracle artifacts_dir=DIR --episodes N --out FOLDER

For every case, each of its prior tasks' priors alone on the target and the target's own prior (the family card's
actors: the mean skill of one prior, rollout.prior_actor), on the first N fixed evaluation reset seeds (the card's
first gates.episodes of them included), with each episode's initial raw yaw offset (the observation's yaw entry at
the reset, peg to hole, not folded by the target's symmetry: a prior turns the peg to ITS shape's nearest
alignment, so which prior fits the target depends on the raw angle, not on the misalignment to the target).
Writes yaw_oracle.csv (case, bin in degrees, source, episodes, success, best: the bin's best single non-target
prior, "" where none succeeds) and yaw_oracle.png. Stage 03b measures the same without the own prior, on
gates.yaw_oracle_episodes (mprrl/domains/peg/oracle.py): the privileged weights of mprrl_oracle_w read that table.

  python -m mprrl.domains.peg.yaw_oracle artifacts_dir=DIR --weights --out FOLDER

reads FOLDER/yaw_oracle.csv and every finished run with one prior per task under DIR/rl that has its checkpoint: the
weights it trains with at the end on its replay buffer's states (rollout.replay_weights), by bin of the state's raw
yaw. The rows of runs FOLDER/weights_vs_yaw.csv already holds and not measured now are kept (a gate over several
sittings, each measuring its own checkpoints). Writes weights_vs_yaw.csv (case, method, seed, bin, states, mean w
per prior, agreement: the mean weight on the bin's best prior, where there is one), weights_vs_yaw_<case>.png
(each method's mean weights per bin over the bins' best) and g7.csv (gate G7 on the peg: each method's agreement
over its replay states in bins with a best prior, admitted at gates.weight_agreement_min).
"""
import sys
from pathlib import Path

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import numpy as np
import pandas as pd
import torch

from mprrl import domains
from mprrl.domains.peg import figures, oracle
from mprrl.domains.peg.env import YAW_OFFSET
from mprrl.infra import artifacts, layout
from mprrl import config
from mprrl.methods import METHODS, method_rule
from mprrl.learners import nets, rollout, weights

def case_rows(cfg, case, reset_seeds):
    """The table's rows of one case: per source (its priors and the target's own) and yaw bin, episodes, success."""
    skills = Path(cfg.artifacts_dir) / "skills"
    case_model = loading.skill_model(artifacts.require(skills / case / layout.SKILL_MODEL))
    own = loading.skill_model(artifacts.require(skills / f"oracle_{case}" / layout.SKILL_MODEL))
    actors = {task: rollout.prior_actor(case_model, task) for task in cfg.cases[case]}
    actors["own"] = rollout.prior_actor(own, case)
    env = domains.get("peg").make_env(case, cfg.env)
    table = oracle.yaw_table(case, env, actors, reset_seeds)
    env.close()
    return table


# ---- the runs' weights against the raw yaw ----
def trained_rule(cfg, case, method, checkpoint):
    """The run's weight rule with its checkpoint's state if its weights move as training goes (FRESH_RULES), else
    None (the replay buffer's stored weights are the ones it trained with)."""
    if METHODS[method].weights not in weights.FRESH_RULES:
        return None
    return rollout.restore_rule(checkpoint, method_rule(cfg, case, method)[1])


def run_weight_rows(cfg, case, method, run_dir, best):
    """Rows of one run: per raw-yaw bin its replay states' mean weights and their agreement with the bin's best."""
    checkpoint = loading.checkpoint(run_dir / layout.CHECKPOINT)
    obs, w, _, _ = rollout.replay_weights(checkpoint, trained_rule(cfg, case, method, checkpoint))
    yaw, w, priors = np.degrees(obs[:, YAW_OFFSET].numpy()), np.asarray(w), list(cfg.cases[case])
    rows = []
    for lo, source in best.items():
        mask = (yaw >= lo) & (yaw < lo + oracle.BIN_DEG)
        mean = w[mask].mean(0) if mask.any() else np.full(len(priors), np.nan)
        rows.append(dict(case=case, method=method, seed=int(run_dir.name.removeprefix("seed")), yaw_lo_deg=lo,
                         states=int(mask.sum()), **{f"w_{p}": float(v) for p, v in zip(priors, mean)},
                         agreement=float(mean[priors.index(source)]) if source else np.nan))
    return rows


def weights_figure(cfg, case, rows, best, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    priors, methods = list(cfg.cases[case]), list(dict.fromkeys(rows.method))
    ncols = min(len(methods), 4)
    nrows = -(-len(methods) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.0 * nrows), layout="constrained", squeeze=False)
    colours = dict(zip(priors, ("C0", "C1", "C2", "C3")))
    for ax in axes.flat[len(methods):]:
        ax.set_visible(False)
    for ax, method in zip(axes.flat, methods):
        mean = rows[rows.method == method].groupby("yaw_lo_deg")[[f"w_{p}" for p in priors]].mean()
        for lo, source in best.items():  # the bin's best single prior, measured (the privileged rule)
            if source:
                ax.axvspan(lo, lo + oracle.BIN_DEG, color=colours[source], alpha=0.15, linewidth=0)
        for p in priors:
            ax.plot(mean.index + oracle.BIN_DEG / 2, mean[f"w_{p}"], marker="o", color=colours[p], label=f"w_{p}")
        gate = g7_table(rows[rows.method == method], 0.5)  # G7's agreement, as g7.csv (the bar is not drawn)
        agreement = f"{gate.agreement.iloc[0]:.2f}" if len(gate) else "-"
        ax.set(xlabel="raw yaw offset at the skill's start (deg)", ylim=(-0.03, 1.03), xticks=range(-90, 91, 30),
               title=f"{method}: G7 {agreement} on the best", ylabel="task weight")
        ax.title.set_fontsize(8)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{case}: weights on the replay states against the raw yaw; shading: the bin's best single "
                 "prior alone (yaw_oracle.csv); G7: the mean weight on it over the states in bins that have one",
                 fontsize=8)
    artifacts.save_figure(path, fig, dpi=cfg.plots.dpi)
    plt.close(fig)


def measured_runs(cfg, case, best):
    """Rows of every finished run with one prior per task under artifacts_dir/rl/<case> that has its checkpoint
    (a run copied from the run store has none: skipped, with a warning)."""
    found = []
    for run_dir in sorted((Path(cfg.artifacts_dir) / "rl" / case).glob("*/seed*")):
        method = run_dir.parent.name
        if METHODS[method].priors != "per_task" or not (run_dir / "summary.json").exists():
            continue
        if (run_dir / layout.CHECKPOINT).exists():
            found += run_weight_rows(cfg, case, method, run_dir, best)
        else:
            print(f"WARNING: {run_dir} skipped: no checkpoint.pt (its replay buffer)", file=sys.stderr)
    return pd.DataFrame(found)


def merged(earlier, fresh):
    """The rows of an earlier sitting's weights_vs_yaw.csv, each run's replaced by its rows measured now: a gate
    over runs made in several sittings (each sitting's checkpoints measured where they were made)."""
    run = ["case", "method", "seed"]
    if fresh.empty or earlier.empty:
        return earlier if fresh.empty else fresh
    kept = earlier.merge(fresh[run].drop_duplicates(), on=run, how="left", indicator=True)
    kept = kept[kept._merge == "left_only"].drop(columns="_merge")
    return pd.concat([kept, fresh], ignore_index=True).sort_values(run + ["yaw_lo_deg"], kind="stable")


def weights_against_yaw(cfg, out):
    """weights_vs_yaw.csv, its figures and g7.csv in `out`, from the runs measured now and the earlier rows there."""
    table = artifacts.read_csv(out / "yaw_oracle.csv", "python -m mprrl.domains.peg.yaw_oracle (without --weights)")
    earlier = pd.read_csv(out / "weights_vs_yaw.csv") if (out / "weights_vs_yaw.csv").exists() else pd.DataFrame()
    rows = []
    for case in cfg.cases:
        best = oracle.best_by_bin(table[table.case == case])
        found = merged(earlier[earlier.case == case] if len(earlier) else earlier, measured_runs(cfg, case, best))
        if len(found):
            weights_figure(cfg, case, found, best, out / f"weights_vs_yaw_{case}.png")
            rows.append(found)
    table = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    artifacts.save_csv(out / "weights_vs_yaw.csv", table)
    gate = g7_table(table, cfg.gates.weight_agreement_min)
    artifacts.save_csv(out / "g7.csv", gate)
    print(gate.to_string(index=False))


def g7_table(rows, bar):
    """Gate G7 on the peg: per case and method, the weight on the bin's best prior averaged over the replay states
    in bins that have one (each run's, then the mean over its seeds); admitted where it is at least `bar`."""
    scored = rows.dropna(subset=["agreement"]).assign(weighted=lambda r: r.agreement * r.states)
    per_run = scored.groupby(["case", "method", "seed"])[["weighted", "states"]].sum()
    per_run["agreement"] = per_run.weighted / per_run.states
    gate = per_run.groupby(["case", "method"]).agreement.agg(["mean", "count"]).reset_index()
    gate = gate.rename(columns={"mean": "agreement", "count": "seeds"})
    return gate.assign(admitted=gate.agreement >= bar, agreement=gate.agreement.round(3))


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--episodes", type=int, default=240, help="fixed evaluation reset seeds per source")
    parser.add_argument("--out", required=True, help="folder for yaw_oracle.csv and yaw_oracle.png")
    parser.add_argument("--weights", action="store_true", help="read the runs' weights against the raw yaw instead")
    args, cfg = config.from_cli(parser, [*sys.argv[1:], "domain=peg"])  # the peg's runs, whatever the profile
    torch.set_num_threads(1)
    if args.weights:
        return weights_against_yaw(cfg, Path(args.out))
    reset_seeds = artifacts.eval_reset_seeds(cfg.seed, args.episodes)
    table = pd.concat([case_rows(cfg, case, reset_seeds) for case in cfg.cases])
    out = Path(args.out)
    artifacts.save_csv(out / "yaw_oracle.csv", table, checked=True)
    figures.yaw_oracle_figure(cfg, table, out / "yaw_oracle.png")
    print(table.pivot_table(index=["case", "yaw_lo_deg"], columns="source", values="success").round(2).to_string())


if __name__ == "__main__":
    main()
