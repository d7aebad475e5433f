"""The results and diagnostics tables with their uncertainty: IQM with stratified-bootstrap CIs beside mean +- std,
and the probability of improvement of each reference (mprrl/learners/stats.py)."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import itertools

import numpy as np
import pandas as pd

from mprrl.learners import stats
from mprrl.report.runs import methods_of


RULE = ("a method is **better** than another only where the CI of P(improvement) excludes 0.5 and the two "
        "methods' IQM CIs neither overlap nor touch; where only the P(improvement) CI excludes 0.5 it is a "
        "**hint**; otherwise their ordering is undecided.")  # stats.verdict decides it


FEW_SEEDS = 5  # below this many seeds results.md warns that the bootstrap's CIs are too narrow


# The per-seed scores whose uncertainty is reported: name -> (what it is, score of one run's eval.csv)
SCORES = {
    "eval_success": ("final eval success", lambda evals: evals["eval_success_rate"].iloc[-1]),
    "eval_auc": ("eval AUC", lambda evals: evals["eval_success_rate"].mean()),
}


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
