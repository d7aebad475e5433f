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
  summary_intervals.png   per case, every row's final-success IQM [95% CI] by family, and P(improvement) of the
                          rows beyond the paper against spirl and mprrl_adaptive (mprrl/report/summary.py)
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
  and the domain's own, where its figures.py has `results` (peg, mprrl/domains/peg/figures.py: waypoints_<case>.png
  and waypoints.csv, the 10-waypoint figure; weights_by_misalignment.csv).
The peer curve: when bench/peer_sb3.py's runs exist (artifacts_dir/peer/<case>/sb3_sac/seed<k>/, made
by `make peer`), SB3's SAC is drawn and tabled as method `sb3_sac` beside the kit's `sac`.
"""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import config

if __name__ == "__main__":
    config.check_cli()  # a bad setting exits 2 here, in about a second, before torch and the simulators load

import sys
from pathlib import Path

import pandas as pd
import torch

from mprrl import config, domains
from mprrl.infra import artifacts, layout
from mprrl.report.curves import evaluation_curves, plot_curves, training_curves
from mprrl.report.evidence import discriminator_on_target, kept_rows, prior_rollouts, table_per_case
from mprrl.report.markdown import provenance_rows, results_markdown
from mprrl.report.runs import PEER, load_runs
from mprrl.report.summary import plot_summary
from mprrl.report.tables import diagnostics_table, improvement_table, results_table
from mprrl.report.videos import rollout_video


def main():
    cfg = read_config()
    domain, results_dir = domains.get(cfg.domain), Path(cfg.results_dir)  # made by the first write
    runs, warnings = load_runs(cfg)  # every checkpoint's digest checked here: a bad one writes nothing
    curves = write_curves(cfg, runs, results_dir)
    tables = write_tables(cfg, domain, runs, curves, results_dir)
    tables["provenance"] = provenance_rows(runs)
    tables["no_checkpoint"] = sum(not (r.dir / layout.CHECKPOINT).exists() for (_, m), rs in runs.items() if m != PEER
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
    """results.csv, improvement.csv, diagnostics.csv, the summary figure drawn from the first two,
    prior_rollouts.csv, discriminator_on_target.csv and config.yaml; returns the tables by name (the per-case
    evidence ones as {case: rows})."""
    results = results_table(cfg, runs, curves)
    tables = {"results": results, "improvement": improvement_table(cfg, runs, results),
              "diagnostics": diagnostics_table(cfg, runs)}
    for name, table in tables.items():
        artifacts.save_csv(results_dir / f"{name}.csv", table)
    plot_summary(cfg, results, tables["improvement"], results_dir / "summary_intervals.png")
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


if __name__ == "__main__":
    main()
