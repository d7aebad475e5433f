"""Stage 05: learning curves, results tables with their uncertainty, and the domain's own figures, from
stage 04's runs.

Reads every run of the configured cases, methods and seeds from the run store results_dir/runs/<case>/<method>/
seed<k>/ (mprrl/infra/run_store.py: stage 04's copy of each finished run's tables, committed with the results), else
from artifacts_dir/rl/<case>/<method>/seed<k>/. A run counts only when complete (its summary.json exists);
missing or unfinished runs are listed as warnings, in the table (n_seeds, "missing") and in the figure legends
("2/3 seeds", "no runs"). Every stored file is checked against its digest, and every complete run's checkpoint.pt
against its own, before anything is written. From the store alone (no artifacts_dir) the curves, results,
improvement and diagnostics are remade byte for byte; what needs the models or the runs' checkpoints (rollout
GIFs, prior rollouts, the discriminators' table, the domain's figures) is kept as an earlier stage 05 made it
(its CSV rows reused in results.md where the stage can); it is remade by stage 05 once artifacts_dir holds the
models again (make skills discriminator) and the checkpoints of the runs it draws (04 --force on those runs).

Headline: the deterministic policy (mean skill / mean action) on rl.eval_episodes fixed reset seeds
every rl.eval_period training episodes (stage 04's eval.csv), mean and POPULATION std (ddof=0) over
seeds, and beside them the interquartile mean (IQM) with its 95% stratified-bootstrap CI
(plots.bootstrap_reps resamples, mprrl/learners/stats.py: rliable) and the probability that each of
plots.improvement_references improves on each other method. Beside the evaluation, the exploring policy's
training episodes: per seed a trailing moving average over plots.smooth_episodes episodes, then mean and std
over seeds.
Writes into results_dir:
  <case>_curves.png       eval success, training success, training return; every method, mean +- std, its
                          last eval success in the legend; a zoomed panel when most methods stay near 0
  eval_curves.csv, curves.csv  the plotted numbers
  results.csv / .md       per case and method: eval success at the end and eval AUC (mean +- std, IQM
                          [95% CI]), eval episodes to plots.success_threshold; training success and
                          episodes beside them
  improvement.csv         per case and reference: P(reference > other) of final eval success and eval AUC,
                          95% CI, and the verdict (better / hint / undecided: mprrl/learners/stats.py, verdict)
  diagnostics.csv         per case and method: final alpha, divergence, floor c, weighted KL, Q, weights
  prior_rollouts.csv      each prior alone on the target (high-level policy fixed at its mean)
  discriminator_on_target.csv  both discriminators on the target's expert demos (evaluation only), all
                          transitions and the two sides of the domain's split (domain.split)
  rollout_<case>.gif      one panel per method: its deterministic policy (best seed's checkpoint.pt) on
                          the first evaluation episode's initial state, every plots.video_every-th step;
                          rollouts.csv holds each episode's seed, steps, return, success, env.EPISODE_INFO
  config.yaml             the resolved config
  and the domain's own (domains.get(cfg.domain).results; peg, mprrl/domains/peg/figures.py: waypoints_<case>.png
  and waypoints.csv, the 10-waypoint figure; weights_by_misalignment.csv).
The peer curve: when bench/peer_sb3.py's runs exist (artifacts_dir/peer/<case>/sb3_sac/seed<k>/, made
by `make peer`), SB3's SAC is drawn and tabled as method `sb3_sac` beside the kit's `sac`.
"""
import io
import itertools
import re
import sys
from pathlib import Path
from typing import NamedTuple

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl.methods import METHODS, skill_model_path, weighted_prior_rule
import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import pandas as pd
import torch
from PIL import Image, ImageDraw, ImageFont

from mprrl import domains
from mprrl.infra import artifacts, run_store
from mprrl import config
from mprrl.learners import demo_data, nets, rollout, stats, weights

# One colour a method, told apart at a glance (Okabe-Ito and Paul Tol's colour-blind-safe sets); the marker
# says the weighting (adaptive o, hard-max s, uniform ^), the line the family: MPR-RL solid (product-prior
# form `_pp`: dash-dot, hollow marker), SPiRL dashed, flat SAC dotted. A method not listed here gets its style
# from style_of's rule.
STYLE = {
    "mprrl_adaptive": dict(color="#0072b2", linestyle="-", marker="o"),
    "mprrl_hardmax": dict(color="#d55e00", linestyle="-", marker="s"),
    "mprrl_uniform": dict(color="#cc79a7", linestyle="-", marker="^"),
    "mprrl_adaptive_pp": dict(color="#44aa99", linestyle="-.", marker="o", markerfacecolor="white"),
    "mprrl_hardmax_pp": dict(color="#999933", linestyle="-.", marker="s", markerfacecolor="white"),
    "mprrl_uniform_pp": dict(color="#882255", linestyle="-.", marker="^", markerfacecolor="white"),
    "mprrl_adaptive_dyn": dict(color="#332288", linestyle="-", marker="p"),
    "mprrl_adaptive_dyn_pp": dict(color="#88ccee", linestyle="-.", marker="p", markerfacecolor="white"),
    "spirl": dict(color="#e69f00", linestyle="--", marker="D"),
    "spirl_oracle": dict(color="#009e73", linestyle="--", marker="v"),
    "sac": dict(color="#555555", linestyle=":", marker="x"),
    "bc_sac": dict(color="#8c564b", linestyle=":", marker="P"),
    "sb3_sac": dict(color="#aa4499", linestyle=":", marker="*"),
    # v4's rows beyond the paper: a hue and marker per weight rule; the weighted-prior start (`_wps`) dark, solid,
    # the pooled start light, long-dashed (v4's first figures gave the oracle weights the adaptive row's blue)
    "mprrl_oracle_w": dict(color="#fb9a99", linestyle=(0, (5, 2)), marker="*"),
    "mprrl_oracle_w_wps": dict(color="#e31a1c", linestyle="-", marker="*"),
    "mprrl_evidence_w": dict(color="#cab2d6", linestyle=(0, (5, 2)), marker="h"),
    "mprrl_evidence_w_wps": dict(color="#6a3d9a", linestyle="-", marker="h"),
    "mprrl_learned_w": dict(color="#9edae5", linestyle=(0, (5, 2)), marker="d"),
    "mprrl_learned_w_wps": dict(color="#17becf", linestyle="-", marker="d"),
    "mprrl_bayes_w_wps": dict(color="#b15928", linestyle="-", marker="X"),
    "mprrl_critic_w": dict(color="#b2df8a", linestyle=(0, (5, 2)), marker="<"),
    "mprrl_critic_w_wps": dict(color="#66a61e", linestyle="-", marker="<"),
    "aspire": dict(color="#f781bf", linestyle=(0, (5, 2)), marker=">"),
    "aspire_wps": dict(color="#c51b7d", linestyle="-", marker=">"),
}
# Colours for methods STYLE does not list, handed out in the order drawn (none is STYLE's, none is black).
EXTRA_COLOURS = ("#33a02c", "#a6cee3", "#fdbf6f", "#bcbd22", "#ff7f00", "#8dd3c7", "#bebada", "#fb8072", "#80b1d3",
                 "#fdb462", "#b3de69", "#fccde5", "#bc80bd", "#ccebc5", "#7f3b08", "#2d004b")
WEIGHTING_MARKERS = {"adaptive": "o", "hardmax": "s", "uniform": "^"}
ZOOM_TOP = 0.1  # a method whose mean eval success never exceeds this is "near 0" (plot_curves' zoomed panel)
PEER = "sb3_sac"  # bench/peer_sb3.py: Stable-Baselines3's SAC with its defaults, the kit's `sac` beside it
RULE = ("a method is **better** than another only where the CI of P(improvement) excludes 0.5 and the two "
        "methods' IQM CIs neither overlap nor touch; where only the P(improvement) CI excludes 0.5 it is a "
        "**hint**; otherwise their ordering is undecided.")  # stats.verdict decides it
FEW_SEEDS = 5  # below this many seeds results.md warns that the bootstrap's CIs are too narrow
# The per-seed scores whose uncertainty is reported: name -> (what it is, score of one run's eval.csv)
SCORES = {
    "eval_success": ("final eval success", lambda evals: evals["eval_success_rate"].iloc[-1]),
    "eval_auc": ("eval AUC", lambda evals: evals["eval_success_rate"].mean()),
}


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
        if (self.dir / "checkpoint.pt").exists():
            return rollout.load_checkpoint(self.dir / "checkpoint.pt")
        return None if self.provenance is None else run_store.load_policy(self.store_dir, self.provenance)


def main():
    cfg = read_config()
    domain, results_dir = domains.get(cfg.domain), Path(cfg.results_dir)  # made by the first write
    runs, warnings = load_runs(cfg)  # every checkpoint's digest checked here: a bad one writes nothing
    curves = write_curves(cfg, runs, results_dir)
    tables = write_tables(cfg, domain, runs, curves, results_dir)
    tables["provenance"] = provenance_rows(runs)
    tables["no_checkpoint"] = sum(not (r.dir / "checkpoint.pt").exists() for (_, m), rs in runs.items() if m != PEER
                                  for r in rs)
    videos_drawn = write_videos(cfg, domain, runs, results_dir)
    figures = domains.figures(cfg.domain)  # the domain's own figures and tables, where it has them
    domain_lines = figures.results(cfg, runs, results_dir) if hasattr(figures, "results") else {}
    write_markdown(cfg, tables, videos_drawn, domain_lines, warnings, results_dir)


def read_config():
    parser = config.make_parser(__doc__)
    _, cfg = config.from_cli(parser)
    torch.set_num_threads(cfg.torch_threads)
    return cfg


def write_curves(cfg, runs, results_dir):
    """<case>_curves.png, curves.csv and eval_curves.csv; {"training": df, "evaluation": df}."""
    curves = {"training": training_curves(cfg, runs), "evaluation": evaluation_curves(runs)}
    for case in cfg.cases:
        plot_curves(cfg, case, runs, curves, results_dir)
    artifacts.save_csv(results_dir / "curves.csv", curves["training"])
    artifacts.save_csv(results_dir / "eval_curves.csv", curves["evaluation"])
    return curves


def write_tables(cfg, domain, runs, curves, results_dir):
    """results.csv, improvement.csv, diagnostics.csv, prior_rollouts.csv, discriminator_on_target.csv and
    config.yaml; returns the tables by name (the per-case evidence ones as {case: rows})."""
    results = results_table(cfg, runs, curves)
    tables = {"results": results, "improvement": improvement_table(cfg, runs, results),
              "diagnostics": diagnostics_table(cfg, runs)}
    for name, table in tables.items():
        artifacts.save_csv(results_dir / f"{name}.csv", table)
    tables["priors"] = table_per_case(cfg, lambda case: prior_rollouts(cfg, domain, case),
                                      results_dir / "prior_rollouts.csv", "prior rollouts on {case}")
    tables["target_d"] = table_per_case(cfg, lambda case: discriminator_on_target(cfg, domain, case),
                                        results_dir / "discriminator_on_target.csv",
                                        "discriminator on the {case} demos")
    artifacts.save_config(cfg, results_dir)
    return tables


def write_videos(cfg, domain, runs, results_dir):
    """rollout_<case>.gif and rollouts.csv; returns {case: "drawn", or "kept" where the GIF of an earlier stage 05
    stays because this one cannot draw it (no checkpoint.pt here, and no policy.pt of the runs in the run store)}."""
    rows, drawn = [], {}
    for case in cfg.cases:
        note = rollout_video(cfg, domain, case, runs, results_dir, rows)
        if not note:
            drawn[case] = "drawn"
        elif (results_dir / f"rollout_{case}.gif").exists():
            print(f"WARNING: rollout_{case}.gif not remade: {note}; the one in {results_dir} is kept",
                  file=sys.stderr)
            drawn[case] = "kept"
            rows += kept_rows(results_dir / "rollouts.csv", case)
        else:
            print(f"WARNING: rollout_{case}.gif skipped: {note}", file=sys.stderr)
    if rows:
        artifacts.save_csv(results_dir / "rollouts.csv", pd.DataFrame(rows))
    return drawn


def write_markdown(cfg, tables, videos_drawn, domain_lines, warnings, results_dir):
    """results.md, last: the Makefile's target."""
    markdown = results_markdown(cfg, tables, videos_drawn, domain_lines, warnings)
    print("\n" + markdown)
    artifacts.write_text(results_dir / "results.md", markdown)
    print(f"wrote {results_dir}/: " + ", ".join(f"{c}_curves.png" for c in cfg.cases)
          + ", curves.csv, eval_curves.csv, results.csv, improvement.csv, diagnostics.csv, results.md"
          + " and the other tables")


# ----------------------------------------------------------------------------------------------
# Runs
# ----------------------------------------------------------------------------------------------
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
                if (run.dir / "checkpoint.pt").exists():  # read later (videos, domain figures)
                    rollout.load_checkpoint(run.dir / "checkpoint.pt", verify_only=True)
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


# ----------------------------------------------------------------------------------------------
# Curves
# ----------------------------------------------------------------------------------------------
def trailing_mean(values, window):
    """Mean of the last `window` values up to and including each position (fewer at the start)."""
    return pd.Series(values, dtype=float).rolling(window, min_periods=1).mean().to_numpy()


def training_curves(cfg, runs):
    """Per seed a trailing average of return and success over the training episodes, then mean and
    population std over seeds per episode: case, method, episode, n_seeds, return_*, success_*."""
    rows, window = [], cfg.plots.smooth_episodes
    for (case, method), seed_runs in runs.items():
        per_seed = [pd.DataFrame({"episode": r.progress["episode"].to_numpy(), "seed": r.seed,
                                  "return": trailing_mean(r.progress["return"], window),
                                  "success": trailing_mean(r.progress["success"].astype(float), window)})
                    for r in seed_runs]
        if per_seed:
            rows.append(over_seeds(pd.concat(per_seed), case, method, ("return", "success")))
    return pd.concat(rows, ignore_index=True)


def evaluation_curves(runs):
    """The deterministic policy's success and return at each evaluation point (episodes done = the
    eval row's episode + 1), mean and population std over seeds: case, method, episode, n_seeds, ..."""
    rows = []
    for (case, method), seed_runs in runs.items():
        per_seed = [pd.DataFrame({"episode": r.evals["episode"].to_numpy() + 1, "seed": r.seed,
                                  "eval_success": r.evals["eval_success_rate"].to_numpy(float),
                                  "eval_return": r.evals["eval_return"].to_numpy(float)}) for r in seed_runs]
        if per_seed:
            rows.append(over_seeds(pd.concat(per_seed), case, method, ("eval_success", "eval_return")))
    return pd.concat(rows, ignore_index=True)


def over_seeds(per_seed, case, method, keys):
    """Mean and population std (ddof=0) over seeds at each episode of a long table (episode, seed, keys)."""
    by_episode = per_seed.groupby("episode")
    out = pd.DataFrame({"n_seeds": by_episode["seed"].count(),
                        **{f"{k}_{stat}": getattr(by_episode[k], stat)(**({"ddof": 0} if stat == "std" else {}))
                           for k in keys for stat in ("mean", "std")}}).reset_index()
    out.insert(0, "method", method)
    out.insert(0, "case", case)
    return out


def style_of(methods):
    """{method: line style} for a figure's methods: STYLE's; a method it does not list gets the next
    EXTRA_COLOURS colour, its weighting's marker (by name; else a hexagon) and its family's line (MPR-RL and
    ASPiRe solid, `_pp` dash-dot with a hollow marker, anything else dashed)."""
    styles, unknown = {}, [m for m in methods if m not in STYLE]
    for k, method in enumerate(unknown):
        product, multi_prior = "_pp" in method, method.startswith(("mprrl", "aspire"))
        styles[method] = dict(color=EXTRA_COLOURS[k % len(EXTRA_COLOURS)],
                              marker=next((mk for w, mk in WEIGHTING_MARKERS.items() if w in method), "h"),
                              linestyle="-." if product else "-" if multi_prior else "--",
                              **({"markerfacecolor": "white"} if product else {}))
    return {m: STYLE.get(m) or styles[m] for m in methods}


def curve_label(method, n_done, n_seeds, last):
    """A legend entry: the method (its seeds if not all ran) and its last evaluation's mean ± std."""
    name = f"{method} (SB3 defaults)" if method == PEER else method
    if n_done == 0:
        return f"{name} (no runs)"
    seeds = "" if n_done == n_seeds else f" ({n_done}/{n_seeds} seeds)"
    spread = f" ± {last.eval_success_std:.2f}" if n_seeds > 1 else ""
    return f"{name}{seeds}: {last.eval_success_mean:.2f}{spread}"


def draw_curve(ax, c, key, style, label, markers_at):
    """One method's mean curve of `key` with its ± std band; markers every len/8 points from markers_at."""
    x, mean, std = c.episode.to_numpy(), c[f"{key}_mean"].to_numpy(), c[f"{key}_std"].to_numpy()
    every = max(1, len(x) // 8)
    ax.plot(x, mean, markevery=(int(markers_at * every), every), markersize=5, linewidth=1.6, label=label,
            **style)
    ax.fill_between(x, mean - std, mean + std, color=style["color"], alpha=0.12, linewidth=0)


def near_zero_methods(methods, per_method):
    """The methods whose mean eval success stays at or below ZOOM_TOP, if they are most (>= half, >= 2) of
    the methods: the curves that pile up at 0; else []."""
    low = [m for m in methods if len(per_method[m]) and per_method[m].eval_success_mean.max() <= ZOOM_TOP]
    return low if len(low) >= max(2, len(methods) / 2) else []


def at_zero(low, per_method):
    """The near-0 methods whose mean eval success is exactly 0 at every evaluation."""
    return [m for m in low if (per_method[m].eval_success_mean == 0).all()]


def name_zeros(ax, zeros, top):
    """A box on ax, its top at `top` (axes fraction), naming the methods at 0 at every evaluation (their lines
    lie on top of each other)."""
    names = "\n".join(", ".join(zeros[i:i + 3]) for i in range(0, len(zeros), 3))
    ax.text(0.02, top, f"at 0 at every evaluation ({len(zeros)}):\n{names}", transform=ax.transAxes,
            va="top", fontsize=7, bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9), zorder=6)


def draw_zoom(ax, zoomed, per_method, styles, methods):
    """The near-0 methods that leave 0 somewhere: their eval success on a zoomed axis."""
    top = 0.0
    for method in zoomed:
        c = per_method[method]
        draw_curve(ax, c, "eval_success", styles[method], None, methods.index(method) / len(methods))
        top = max(top, float((c.eval_success_mean + c.eval_success_std).max()))
    ax.set_ylim(-0.002, 1.1 * min(max(top, 0.02), 2 * ZOOM_TOP))
    ax.set(xlabel="training episodes done", ylabel="success rate",
           title=f"zoom: the methods that stay at or below {ZOOM_TOP:g} but leave 0")


def plot_curves(cfg, case, runs, curves, results_dir):
    """<case>_curves.png: the deterministic evaluation's success (the headline; each method's last value in
    the legend), then training success and return (moving averages), every method, mean +- std over seeds.
    When most methods stay near 0, a box names those at exactly 0 and a zoomed panel beside the headline
    draws the others apart."""
    plots, n_seeds, methods = cfg.plots, cfg.rl.seeds, methods_of(cfg, case, runs)
    styles, evaluation, training = style_of(methods), curves["evaluation"], curves["training"]
    per_method = {m: evaluation[(evaluation.case == case) & (evaluation.method == m)] for m in methods}
    low = near_zero_methods(methods, per_method)
    zeros = at_zero(low, per_method)
    zoomed = [m for m in low if m not in zeros]
    fig, axes = plt.subplots(1, 4 if zoomed else 3, figsize=(22 if zoomed else 17, 4.5))
    ax_eval, ax_succ, ax_ret = axes[0], axes[-2], axes[-1]
    for i, method in enumerate(methods):
        n_done, style = len(runs[case, method]), styles[method]
        last = per_method[method].iloc[-1] if n_done else None
        label = curve_label(method, n_done, n_seeds, last)
        if n_done == 0:  # keep it in the legend so a missing method is never silently dropped
            ax_eval.plot([], [], label=label, **style)
            continue
        c = training[(training.case == case) & (training.method == method)]
        draw_curve(ax_eval, per_method[method], "eval_success", style, label, i / len(methods))
        draw_curve(ax_succ, c, "success", style, None, i / len(methods))
        draw_curve(ax_ret, c, "return", style, None, i / len(methods))
    if zoomed:
        axes[1].sharex(ax_eval)
        draw_zoom(axes[1], zoomed, per_method, styles, methods)
    if len(zeros) > 1 and zoomed:
        name_zeros(axes[1], zeros, top=0.97)
    elif len(zeros) > 1:
        name_zeros(ax_eval, zeros, top=0.6)  # below the threshold line, above the zeros
    ax_eval.set(xlabel="training episodes done", ylabel="success rate", ylim=(-0.03, 1.03),
                title=f"{case}: deterministic policy, {cfg.rl.eval_episodes} fixed episodes")
    ax_succ.set(xlabel="training episode", ylabel="success rate", ylim=(-0.03, 1.03),
                title=f"training episodes (moving avg {plots.smooth_episodes})")
    ax_ret.set(xlabel="training episode", ylabel="episode return",
               title=f"training return (moving avg {plots.smooth_episodes})")
    for ax in (ax_eval, ax_succ):
        ax.axhline(plots.success_threshold, color="0.45", linewidth=1.0, linestyle=(0, (6, 3)),
                   label=f"success threshold {plots.success_threshold:g}" if ax is ax_eval else None)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    spread = "mean ± std over seeds (ddof=0)" if n_seeds > 1 else "1 seed: no spread"
    ax_ret.legend(*ax_eval.get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.02, 0.5),
                  fontsize=8, title=f"method: last eval success\n{spread}", title_fontsize=8)
    fig.tight_layout()
    artifacts.save_figure(results_dir / f"{case}_curves.png", fig, dpi=plots.dpi)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------
# Results and diagnostics tables, with their uncertainty
# ----------------------------------------------------------------------------------------------
def mean_std(values):
    """(mean, population std) of the finite values, NaN if there are none."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return (float(values.mean()), float(values.std(ddof=0))) if len(values) else (np.nan, np.nan)


def nanmean_or_nan(values):
    """np.nanmean, NaN without its warning where every value is NaN (a tail of episodes without updates)."""
    return np.nanmean(values) if not np.isnan(values).all() else np.nan


def first_crossing(episodes, values, threshold):
    """The first episode count at which values >= threshold, NaN if never."""
    crossed = np.flatnonzero(np.asarray(values) >= threshold)
    return float(episodes[crossed[0]]) if len(crossed) else np.nan


def seed_scores(seed_runs, score):
    """SCORES[score] of every run that was evaluated: one finite value per seed."""
    values = np.array([SCORES[score][1](r.evals) for r in seed_runs if len(r.evals)], dtype=float)
    return values[np.isfinite(values)]


def iqm_columns(cfg, score, values):
    """{<score>_iqm, _iqm_lo, _iqm_hi}: the IQM and its 95% stratified-bootstrap CI (NaN without runs;
    the CI NaN for one seed), the bootstrap seeded from cfg.seed."""
    iqm = stats.iqm_with_ci(values, cfg.plots.bootstrap_reps, cfg.seed) if len(values) else (np.nan,) * 3
    return dict(zip((f"{score}_iqm", f"{score}_iqm_lo", f"{score}_iqm_hi"), iqm))


def results_table(cfg, runs, curves):
    """Per case and method, led by the deterministic evaluation: success at the last evaluation and
    the eval AUC (mean +- std, IQM [95% CI]), episodes to plots.success_threshold on the mean evaluation
    curve; training success beside it."""
    plots, rows = cfg.plots, []
    training, evaluation = curves["training"], curves["evaluation"]
    for (case, method), seed_runs in runs.items():
        final = [r.progress["success"].astype(float).to_numpy()[-plots.final_episodes:].mean() for r in seed_runs]
        scores = {score: seed_scores(seed_runs, score) for score in SCORES}
        ev = evaluation[(evaluation.case == case) & (evaluation.method == method)]
        c = training[(training.case == case) & (training.method == method)]
        # training curve: count a crossing only once the trailing window is full (not a lucky first episode)
        window = min(plots.smooth_episodes, len(c))
        train_to = first_crossing(c.episode.to_numpy()[window - 1:] + 1, c.success_mean.to_numpy()[window - 1:],
                                  plots.success_threshold) if len(c) else np.nan
        eval_to = first_crossing(ev.episode.to_numpy(), ev.eval_success_mean.to_numpy(),
                                 plots.success_threshold) if len(ev) else np.nan
        rows.append(dict(
            case=case, method=method, n_seeds=len(seed_runs), seeds_configured=cfg.rl.seeds,
            missing_seeds=" ".join(str(s) for s in range(cfg.rl.seeds) if s not in {r.seed for r in seed_runs}),
            episodes=int(min(len(r.progress) for r in seed_runs)) if seed_runs else 0,
            **dict(zip(("eval_success_mean", "eval_success_std"), mean_std(scores["eval_success"]))),
            **iqm_columns(cfg, "eval_success", scores["eval_success"]),
            eval_episodes_to_threshold=eval_to,
            **dict(zip(("eval_auc_mean", "eval_auc_std"), mean_std(scores["eval_auc"]))),
            **iqm_columns(cfg, "eval_auc", scores["eval_auc"]),
            **dict(zip(("final_success_mean", "final_success_std"), mean_std(final))),
            train_episodes_to_threshold=train_to))
    return pd.DataFrame(rows)


def improvement_table(cfg, runs, results):
    """Per case, reference (plots.improvement_references) and score: P(reference > other) with its 95% bootstrap
    CI for every other method with runs, and what it decides by stats.verdict (with both methods' IQM CIs from
    the results table): `decided` = the winner ("better"), "hint: <winner>", or "undecided". No rows for a
    reference without runs on the case."""
    columns = ["case", "score", "reference", "other", "p", "p_lo", "p_hi", "decided"]
    iqm_ci = results.set_index(["case", "method"])
    tables = []
    for case in cfg.cases:
        methods = methods_of(cfg, case, runs)
        for reference, score in itertools.product(cfg.plots.improvement_references, SCORES):
            if reference not in methods:
                continue
            table = stats.improvement_table({m: seed_scores(runs[case, m], score) for m in methods}, reference,
                                            cfg.plots.bootstrap_reps, cfg.seed)
            ci = lambda m: tuple(iqm_ci.loc[(case, m), [f"{score}_iqm_lo", f"{score}_iqm_hi"]])
            table["decided"] = [decided_cell(stats.verdict(lo, hi, ci(reference), ci(other)), reference, other)
                                for other, lo, hi in zip(table.other, table.p_lo, table.p_hi)]
            if len(table):
                tables.append(table.assign(case=case, score=score))
    return pd.concat(tables, ignore_index=True)[columns] if tables else pd.DataFrame(columns=columns)


def decided_cell(verdict, reference, other):
    """improvement.csv's `decided`: the winner's name, "hint: <name>" or "undecided"."""
    strength, winner = verdict
    if strength == "undecided":
        return "undecided"
    name = reference if winner == "a" else other
    return name if strength == "better" else f"hint: {name}"


def diagnostics_table(cfg, runs):
    """Per case and method, the learner over the last plots.final_episodes training episodes: alpha,
    the regularised divergence (the updates' batch mean), the floor c of the weighted KL, the weighted
    KL at the visited states, critic loss and Q, and on a domain that logs it the weights' agreement with the
    oracle's (w_oracle_agreement, gate G7's measurement on the training states); and the mean weight on each
    prior over all episodes."""
    rows = []
    agreement = any("w_oracle_agreement" in r.progress for seed_runs in runs.values() for r in seed_runs)
    for (case, method), seed_runs in runs.items():
        if not seed_runs:
            continue
        row = dict(case=case, method=method, n_seeds=len(seed_runs))
        for key in ("alpha", "divergence", "floor", "kl", "critic_loss", "q") + (("w_oracle_agreement",) * agreement):
            tail = [nanmean_or_nan(r.progress[key].to_numpy(float)[-cfg.plots.final_episodes:])
                    if key in r.progress else np.nan for r in seed_runs]
            row.update(zip((f"final_{key}_mean", f"final_{key}_std"), mean_std(tail)))
        for prior in cfg.cases[case]:  # mean weight on each prior over all training episodes and seeds
            row[f"w_{prior}"] = mean_std([r.progress[f"w_{prior}"].mean() for r in seed_runs])[0]
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# Evidence tables: the priors alone, the discriminators on the target's demos
# ----------------------------------------------------------------------------------------------
def table_per_case(cfg, make_rows, csv_path, what):
    """{case: rows} of make_rows(case) for every case that has its inputs, saved as one CSV with a case
    column; a case whose make_rows returns a string (what is missing) is skipped with a warning.
    Rows may be grouped ({group: rows}, e.g. per discriminator); the CSV then has a `group` column."""
    tables = {case: make_rows(case) for case in cfg.cases}
    for case, found in tables.items():
        if isinstance(found, str):
            kept = kept_rows(csv_path, case)  # an earlier stage 05's rows, made when the inputs were there
            print(f"WARNING: {what.format(case=case)} " + (f"not remade: {found}; its rows in {csv_path} are kept"
                                                           if kept else f"skipped: {found}"), file=sys.stderr)
            tables[case] = regroup(kept) if kept else found
    tables = {case: found for case, found in tables.items() if not isinstance(found, str)}
    flat = [dict(case=c, **({} if g is None else {"group": g}), **row) for c, found in tables.items()
            for g, rows in (found.items() if isinstance(found, dict) else [(None, found)]) for row in rows]
    if flat:
        artifacts.save_csv(csv_path, pd.DataFrame(flat))
    return tables


def kept_rows(csv_path, case):
    """The rows of `case` in the table an earlier stage 05 wrote at csv_path (for an output whose inputs, models
    or checkpoints, are absent now: stage 05 on the run store alone), or [] if there are none."""
    if not Path(csv_path).exists():
        return []
    table = pd.read_csv(csv_path)
    return table[table.case == case].to_dict("records") if "case" in table else []


def regroup(rows):
    """table_per_case's {group: rows} (or rows) of a case's rows as saved in its CSV (case, group, ...)."""
    strip = lambda r: {k: v for k, v in r.items() if k not in ("case", "group")}
    if "group" not in rows[0]:
        return [strip(r) for r in rows]
    return {g: [strip(r) for r in rows if r["group"] == g] for g in dict.fromkeys(r["group"] for r in rows)}


def prior_rollouts(cfg, domain, case):
    """Each prior task's prior, the pooled prior and the target's own (oracle) prior rolled out on the
    target: rows (prior, episodes, success_rate, mean_return), or what is missing."""
    skills = Path(cfg.artifacts_dir) / "skills"
    paths = {"case": skills / case / "skill_model.pt", "oracle": skills / f"oracle_{case}" / "skill_model.pt"}
    for path in paths.values():
        if not path.exists():
            return f"no {path} (made by {artifacts.MADE_BY['skills']})"
    models = {k: nets.load_skill_model(p) for k, p in paths.items()}
    sources = [(name, models["case"]) for name in [*cfg.cases[case], "pooled"]] + [(case, models["oracle"])]
    env, rows = domain.make_env(case, cfg.env), []
    seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.plots.prior_rollout_episodes)  # the eval seeds and more
    for name, model in sources:
        act = rollout.prior_actor(model, name)
        results = [rollout.episode(env, act, seed) for seed in seeds]  # the high-level policy at the prior's mean
        label = f"{name} (oracle)" if name == case else name
        rows.append(dict(prior=label, episodes=len(seeds),
                         success_rate=float(np.mean([r["success"] for r in results])),
                         mean_return=float(np.mean([r["return"] for r in results]))))
    env.close()
    return rows


def discriminator_on_target(cfg, domain, case):
    """Both discriminators' softmax on the target task's expert transitions: {"demos" | "dynamics":
    rows for all transitions and each side of domain.split (transitions, n, softmax_<prior>,
    argmax_<prior>)}, or a string saying what is missing. Only reads the target's demos to evaluate D."""
    out = {}
    for kind, folder in (("demos", case), ("dynamics", f"{case}_dynamics")):
        disc_path = Path(cfg.artifacts_dir) / "discriminator" / folder / "discriminator.pt"
        demo_path = demo_data.demo_path(cfg, case)
        for path, stage in ((disc_path, "discriminator"), (demo_path, "demos")):
            if not path.exists():
                return f"no {path} (made by {artifacts.MADE_BY[stage]})"
        out[kind] = discriminator_rows(cfg, domain, case, *nets.load_discriminator(disc_path))
    return out


def discriminator_rows(cfg, domain, case, disc, priors):
    demo = demo_data.load_demos(cfg, case)
    obs, act, nobs = (torch.as_tensor(demo[k], dtype=torch.float32) for k in ("obs", "actions", "next_obs"))
    with torch.no_grad():
        probs = torch.softmax(disc(obs, act, nobs), dim=-1).numpy()
    inside, (name_in, name_out) = domain.split(cfg, priors, demo["obs"], demo["actions"], demo["next_obs"])
    inside = np.asarray(inside, dtype=bool)
    rows = []
    for name, mask in (("all", np.ones(len(probs), bool)), (name_in, inside), (name_out, ~inside)):
        if not mask.any():
            continue
        picked = np.bincount(probs[mask].argmax(1), minlength=len(priors)) / mask.sum()
        rows.append(dict(transitions=name, n=int(mask.sum()),
                         **{f"softmax_{p}": float(probs[mask, i].mean()) for i, p in enumerate(priors)},
                         **{f"argmax_{p}": float(picked[i]) for i, p in enumerate(priors)}))
    return rows


# ----------------------------------------------------------------------------------------------
# Rollout videos
# ----------------------------------------------------------------------------------------------
def label_frame(image, lines):
    """Draw text lines [(text, colour)] at the top left of an RGB PIL image, on a white backing."""
    draw, font = ImageDraw.Draw(image), ImageFont.load_default(size=11)
    y = 2
    for text, colour in lines:
        box = draw.textbbox((4, y), text, font=font)
        draw.rectangle((box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1), fill="white")
        draw.text((4, y), text, fill=colour, font=font)
        y = box[3] + 3
    return image


def gif_bytes(frames, duration_ms, hold_ms=1500):
    """An animated GIF of RGB PIL frames with one palette for all (from the first and the last frame)."""
    first, last = frames[0], frames[-1]
    both = Image.new("RGB", (first.width, 2 * first.height))
    both.paste(first, (0, 0))
    both.paste(last, (0, first.height))
    palette = both.quantize(colors=96, method=Image.Quantize.MEDIANCUT)
    indexed = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    buf = io.BytesIO()
    indexed[0].save(buf, format="GIF", save_all=True, append_images=indexed[1:], loop=0,
                    duration=[duration_ms] * (len(frames) - 1) + [hold_ms])
    return buf.getvalue()


def best_seed(seed_runs):
    """The evaluated run with the best last evaluation (success rate, then return); ties: the lowest seed."""
    evaluated = [r for r in seed_runs if len(r.evals)]
    last_eval = lambda r: (-r.evals["eval_success_rate"].iloc[-1], -r.evals["eval_return"].iloc[-1], r.seed)
    return min(evaluated, key=last_eval) if evaluated else None


def outcome_label(ep, episode_info):
    """The last frame's label: success (green) or not (red), with the episode's EPISODE_INFO values."""
    values = "".join(f", {key} {ep[key]:.3g}" for key in episode_info)
    return (f"success, step {ep['steps']}{values}", "green") if ep["success"] else \
        (f"no success{values}", "red")


def rollout_video(cfg, domain, case, runs, results_dir, rows):
    """Draw rollout_<case>.gif, one panel per method of rl.methods, and append a row per method to
    `rows`; return None, or why it could not.

    Each method's best complete seed (last evaluation's success rate, then return) is rebuilt from its
    checkpoint.pt (rollout.deterministic_actor) and run from the initial state of the first evaluation
    episode (artifacts.eval_reset_seeds): stage 04's evaluation episode. A frame every
    plots.video_every steps and the last; a method that finishes early holds its last frame; played
    in real time (env.metadata render_fps)."""
    width = cfg.plots.video_width
    env = domain.make_env(case, cfg.env, render_mode="rgb_array")
    panels, skill_models = [], {}
    for method in cfg.rl.methods:
        run = best_seed(runs.get((case, method), []))
        missing = [path for path in rule_inputs(cfg, domain, case, method) if not path.exists()]
        if run is not None and missing:  # e.g. the peg's yaw table in a fresh clone: 03b's, not in the input store
            print(f"WARNING: rollout of {case}/{method} skipped: no {missing[0]} (made by "
                  f"{artifacts._maker(missing[0], None)})", file=sys.stderr)
            continue
        checkpoint = None if run is None else run.acting_checkpoint()  # read only for a panel that can be drawn
        if checkpoint is None:
            continue
        if "critic" not in checkpoint["agent"] and restores_critic(method):
            print(f"WARNING: rollout of {case}/{method} skipped: its weight rule is restored with the run's critic, "
                  f"which the run store's {run_store.POLICY} does not keep (its checkpoint.pt would draw it)",
                  file=sys.stderr)
            continue
        skill_model = None
        if METHODS[method].learner == "skill":
            path = skill_model_path(cfg, case, method)
            if not path.exists():
                print(f"WARNING: rollout of {case}/{method} skipped: no {path}", file=sys.stderr)
                continue
            if path not in skill_models:
                skill_models[path] = nets.load_skill_model(path)
            skill_model = skill_models[path]
        frames, row = rollout_panel(cfg, env, case, method, run, checkpoint, skill_model)
        panels.append(frames)
        rows.append(dict(case=case, **row))
    env.close()
    if not panels:
        return f"no complete RL run with a checkpoint.pt or a stored {run_store.POLICY}"
    duration = round(1000 * cfg.plots.video_every / env.metadata["render_fps"])
    grid = tile_panels(panels, width, width * 3 // 4)
    artifacts.write_bytes(results_dir / f"rollout_{case}.gif", gif_bytes(grid, duration))
    return None


def restores_critic(method):
    """The method acts with a weight rule that rollout.restore_rule attaches the run's critic to (weights.CRITIC_RULES,
    with the weighted-prior start: the pooled start's actor reads no weights)."""
    spec = METHODS[method]
    return spec.start == "weighted_prior" and spec.weights in weights.CRITIC_RULES


def rule_inputs(cfg, domain, case, method):
    """The files the weight rule of a weighted-prior-start method reads to act (of stage 04's method_inputs): its
    discriminator, or the domain's oracle table; [] for every other method, whose actor reads no weights."""
    spec = METHODS[method]
    if spec.start != "weighted_prior":
        return []
    disc = [artifacts.discriminator_path(cfg, case, spec.discriminator)] if spec.discriminator else []
    oracle = domain.oracle_inputs(cfg, case) if spec.weights == "oracle" and hasattr(domain, "oracle_inputs") \
        else []
    return disc + oracle


def rollout_panel(cfg, env, case, method, run, checkpoint, skill_model):
    """One method's labelled frames of its evaluation episode, and the episode's row for rollouts.csv."""
    every, width = cfg.plots.video_every, cfg.plots.video_width
    height, reset_seed = width * 3 // 4, artifacts.eval_reset_seeds(cfg.seed, 1)[0]
    act = rollout.deterministic_actor(checkpoint, METHODS[method], skill_model,
                                      weighted_prior_rule(cfg, case, method))
    shots = []

    def grab(t, info):
        if t % every == 0:
            shots.append((t, env.render(width, height)))
    ep = rollout.episode(env, act, reset_seed, on_step=grab)
    if shots[-1][0] != ep["steps"]:
        shots.append((ep["steps"], env.render(width, height)))  # the episode's last state
    outcome = outcome_label(ep, env.EPISODE_INFO)
    text = lambda t: [(f"{method} (seed {run.seed})", "black"), (f"step {t}", "black")] + \
        ([outcome] if t == ep["steps"] else [])
    frames = [label_frame(Image.fromarray(img), text(t)) for t, img in shots]
    return frames, dict(method=method, seed=run.seed, reset_seed=reset_seed, steps=ep["steps"],
                        success=ep["success"], **{key: ep[key] for key in env.EPISODE_INFO},
                        episode_return=ep["return"], frames=len(shots))


def tile_panels(panels, width, height, max_cols=4):
    """One frame per time step: the methods' panels side by side, max_cols a row; a finished panel holds."""
    cols = min(max_cols, len(panels))
    grid = [Image.new("RGB", (cols * width, -(-len(panels) // cols) * height), "white")
            for _ in range(max(map(len, panels)))]
    for i, frames in enumerate(panels):
        for j, tile in enumerate(grid):
            tile.paste(frames[min(j, len(frames) - 1)], ((i % cols) * width, (i // cols) * height))
    return grid


# ----------------------------------------------------------------------------------------------
# results.md
# ----------------------------------------------------------------------------------------------
def fmt(mean, std=None, digits=2):
    """A table cell: "mean ± std", or just the value without std; "-" for a missing (NaN) value."""
    if not np.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" if std is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def fmt_ci(value, lo, hi, digits=2):
    """A table cell: "value [lo, hi]"; "value (no CI)" where the CI is undefined (one seed); "-" if NaN."""
    if not np.isfinite(value):
        return "-"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{value:.{digits}f} (no CI)"
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_rows(rows, columns):
    """A markdown table of dict rows: columns = [(header, key or formatter)]."""
    cell = lambda r, k: k(r) if callable(k) else (fmt(r[k]) if isinstance(r[k], float) else str(r[k]))
    return ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns),
            *("| " + " | ".join(cell(r, k) for _, k in columns) + " |" for r in rows), ""]


def results_markdown(cfg, tables, videos_drawn, domain_lines, warnings):
    """results.md: how to read it, then per case the results, P(improvement), the regulariser, what the
    priors do alone, what the discriminators say, the domain's own lines, the figures."""
    lines = markdown_preamble(cfg)
    for case in cfg.cases:
        lines += [f"### case `{case}` (priors: {', '.join(cfg.cases[case])})", ""]
        lines += results_section(cfg, tables["results"], case)
        lines += improvement_section(cfg, tables["improvement"], case)
        lines += diagnostics_section(cfg, tables["diagnostics"], case)
        lines += evidence_section(cfg, case, tables)
        lines += domain_lines.get(case, [])
        lines += [f"![{case} learning curves]({case}_curves.png)", ""]
        if case in videos_drawn:
            lines += [f"![{case} rollouts](rollout_{case}.gif)", ""]
            if videos_drawn[case] == "kept":
                lines += [f"(rollout_{case}.gif and its rows of rollouts.csv are kept from an earlier stage 05: "
                          f"this one had no checkpoint.pt or stored {run_store.POLICY} of the runs.)", ""]
    if warnings:
        lines += [f"Runs not complete ({len(warnings)}): " + ", ".join(warnings), ""]
    if tables["no_checkpoint"]:
        lines += [f"{tables['no_checkpoint']} run(s) have no checkpoint.pt in artifacts_dir (read from the run store "
                  f"alone): what is drawn from checkpoints or models and could not be remade (the domain's figures, "
                  f"the tables of the priors and discriminators, and the rollout GIFs where the store has no "
                  f"{run_store.POLICY}) is left as an earlier stage 05 made it, or left out.", ""]
    lines += provenance_section(tables["provenance"])
    return "\n".join(lines)


def provenance_rows(runs):
    """One row per group of runs made with the same commit, CPU and numerics (the runs' provenance.json in the
    run store); runs read from artifacts_dir alone form a group without provenance."""
    groups = {}
    for (case, method), seed_runs in runs.items():
        for r in seed_runs:
            p = r.provenance or {}
            mkl = re.search(r"Version ([\w.]+)", p.get("mkl") or "")
            commit = "not in the run store" if not p else \
                f"`{(p['commit'] or 'unknown')[:10]}`" + (" (uncommitted changes)" if p["dirty"] else "")
            key = (commit,
                   p.get("cpu", {}).get("model", "-"), ", ".join(p.get("cpu", {}).get("flags") or []) or "-",
                   p.get("cpu_capability", "-"), p.get("torch", "-"), mkl.group(1) if mkl else "-",
                   p.get("numerics", "-"))
            group = groups.setdefault(key, {"cases": {}, "dates": []})
            group["cases"][case] = group["cases"].get(case, 0) + 1
            group["dates"] += [p["date"][:10]] if p else []
    return [dict(zip(("commit", "cpu", "flags", "aten", "torch", "mkl", "numerics"), key),
                 runs=sum(g["cases"].values()), cases=", ".join(f"{c} {n}" for c, n in g["cases"].items()),
                 dates=" to ".join(dict.fromkeys([min(g["dates"]), max(g["dates"])])) if g["dates"] else "-")
            for key, g in groups.items()]


def provenance_section(rows):
    """results.md's table of where the runs were made (commit, CPU, torch / MKL, numerics settings)."""
    return ["## Where the runs were made", "",
            "From the run store (runs/<case>/<method>/seed<k>/provenance.json beside this file): the runs of "
            "one commit, CPU and numerics form a group.", ""] + markdown_rows(rows, [
        ("runs", "runs"), ("per case", "cases"), ("commit", "commit"), ("CPU", "cpu"), ("CPU flags", "flags"),
        ("ATen code path", "aten"), ("torch", "torch"), ("MKL", "mkl"), ("numerics", "numerics"),
        ("dates", "dates")])


def markdown_preamble(cfg):
    plots, thr = cfg.plots, f"{cfg.plots.success_threshold:.0%}"
    return [f"# Results (profile `{cfg.profile}`, {cfg.rl.seeds} seed(s) per method)", "",
            f"Mean ± std (ddof=0) over seeds. **Eval**: the deterministic policy (mean skill / mean action) on "
            f"{cfg.rl.eval_episodes} fixed reset seeds every {cfg.rl.eval_period} training episodes; episodes to "
            f"{thr} on the mean eval curve; eval AUC = mean over the evaluation points. Training success: the "
            f"exploring policy's last {plots.final_episodes} training episodes, and episodes to {thr} on its "
            f"moving average ({plots.smooth_episodes} episodes, window full).", "",
            f"Uncertainty (rliable, mprrl/learners/stats.py): IQM = interquartile mean over seeds (floor(n/4) seeds cut "
            f"from each end, so with fewer than 4 seeds it is the mean) with its 95% stratified-bootstrap CI "
            f"({plots.bootstrap_reps} resamples, seed {cfg.seed}); P(`reference` > other) = the probability "
            f"that a random seed of the reference ({', '.join(f'`{m}`' for m in plots.improvement_references)}) "
            f"scores higher than one of the other method (ties 1/2), 95% CI. "
            f"One seed has no CI.", "",
            f"**Rule** (mprrl/learners/stats.py, `verdict`): {RULE}", ""] + ([
            f"With {cfg.rl.seeds} seeds the bootstrap's CIs are too narrow (a resample of {cfg.rl.seeds} seeds "
            f"takes few distinct values; every seed below every seed of the other gives P = 0 [0.00, 0.00]): "
            f"even a \"better\" is provisional.", ""] if 1 < cfg.rl.seeds < FEW_SEEDS else [])


def results_section(cfg, table, case):
    thr = f"{cfg.plots.success_threshold:.0%}"
    lines = [f"| method | seeds | eval success (end) | IQM [95% CI] | eval episodes to {thr} | eval AUC | "
             f"IQM [95% CI] | training success (end) | training episodes to {thr} |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in table[table.case == case].itertuples():
        if r.n_seeds == 0:
            lines.append(f"| {r.method} | 0/{r.seeds_configured} **missing** | - | - | - | - | - | - | - |")
            continue
        seeds = f"{r.n_seeds}/{r.seeds_configured}" + (f" (missing: {r.missing_seeds})" if r.missing_seeds else "")
        reached = lambda v: f"{int(v)}" if np.isfinite(v) else f"not reached ({r.episodes} ep.)"
        lines.append(f"| {r.method} | {seeds} | **{fmt(r.eval_success_mean, r.eval_success_std)}** | "
                     f"{fmt_ci(r.eval_success_iqm, r.eval_success_iqm_lo, r.eval_success_iqm_hi)} | "
                     f"{reached(r.eval_episodes_to_threshold)} | {fmt(r.eval_auc_mean, r.eval_auc_std)} | "
                     f"{fmt_ci(r.eval_auc_iqm, r.eval_auc_iqm_lo, r.eval_auc_iqm_hi)} | "
                     f"{fmt(r.final_success_mean, r.final_success_std)} | "
                     f"{reached(r.train_episodes_to_threshold)} |")
    return lines + [""]


def improvement_section(cfg, improvement, case):
    """Per reference: P(reference > other) per other method, for each score, with the CI and what it decides."""
    headers = ["vs method"] + [f"P(>), {SCORES[s][0]} [95% CI] | decided" for s in SCORES]
    lines = []
    for reference in cfg.plots.improvement_references:
        rows = improvement[(improvement.case == case) & (improvement.reference == reference)]
        if rows.empty:
            lines += [f"P(improvement): `{reference}` has no runs on {case} (or there is no other method).", ""]
            continue
        lines += [f"Probability of improvement of `{reference}` over each method (> 0.5: {reference} tends to win; "
                  f"better / hint / undecided by the rule above).", "",
                  "| " + " | ".join(headers) + " |",
                  "|---|" + "---|---|" * len(SCORES)]
        for other in dict.fromkeys(rows.other):
            cells = []
            for score in SCORES:
                r = rows[(rows.other == other) & (rows.score == score)].iloc[0]
                cells += [fmt_ci(r.p, r.p_lo, r.p_hi), r.decided if ":" in r.decided or r.decided == "undecided"
                          else f"{r.decided} better"]
            lines.append(f"| vs {other} | " + " | ".join(cells) + " |")
        lines += [""]
    return lines


def diagnostics_section(cfg, diagnostics, case):
    priors, agreement = list(cfg.cases[case]), "final_w_oracle_agreement_mean" in diagnostics
    weights_note = (" The weights' agreement with the privileged oracle's, sum_i w_i oracle_i at each skill's start "
                    "(gate G7's measurement; the oracle never acts): for the methods with one prior per task."
                    if agreement else "")
    lines = [f"Learner, last {cfg.plots.final_episodes} training episodes: alpha (skill-space: weight of the "
             f"divergence, tuned towards delta = {cfg.rl.target_divergence:g}; flat SAC: entropy weight), the "
             f"regularised divergence D (weighted KL or KL to the product prior, batch mean), the floor c = "
             f"sum_i w_i KL(pi*||p_i) of the weighted KL (0 for one prior), the weighted KL at the visited "
             f"states, Q; mean weight on each prior over all training episodes.{weights_note}", "",
             "| method | alpha | D | floor c | weighted KL | Q | " + " | ".join(f"w {p}" for p in priors) + " |"
             + (" oracle agreement |" if agreement else ""),
             "|---|---|---|---|---|---|" + "---|" * (len(priors) + agreement)]
    for r in diagnostics[diagnostics.case == case].to_dict("records"):
        cell = lambda key, d=2: fmt(r[f"final_{key}_mean"], r[f"final_{key}_std"], d)
        lines.append(f"| {r['method']} | {cell('alpha')} | {cell('divergence', 1)} | {cell('floor', 1)} | "
                     f"{cell('kl', 1)} | {cell('q', 1)} | " + " | ".join(fmt(r[f"w_{p}"]) for p in priors) + " |"
                     + (f" {cell('w_oracle_agreement')} |" if agreement else ""))
    return lines + [""]


def evidence_section(cfg, case, tables):
    """The per-case evidence tables of results.md (those whose inputs exist)."""
    priors, lines = list(cfg.cases[case]), []
    if case in tables["priors"]:
        lines += [f"What the priors do alone on {case}: the high-level policy fixed at each prior's mean skill, "
                  f"{cfg.plots.prior_rollout_episodes} fixed episodes each. Where a non-target prior alone "
                  f"succeeds as often as the methods, this case does not test transfer.", ""]
        lines += markdown_rows(tables["priors"][case], [("prior", "prior"), ("episodes", "episodes"),
                                                        ("success", "success_rate"),
                                                        ("mean return", "mean_return")])
    if case in tables["target_d"]:
        for kind, rows in tables["target_d"][case].items():
            lines += [f"Discriminator `{kind}` on the {case} expert's demos (never used for training): mean "
                      f"softmax, and the share of transitions whose argmax (hard-max) is each prior; all "
                      f"transitions and the two sides of the domain's split.", ""]
            lines += markdown_rows(rows, [("transitions", "transitions"), ("n", "n")]
                                   + [(f"softmax {p}", f"softmax_{p}") for p in priors]
                                   + [(f"argmax {p}", f"argmax_{p}") for p in priors])
    return lines


if __name__ == "__main__":
    main()
