"""results.md: the tables of stage 05 as markdown, with the uncertainty rule and the runs' provenance."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import re

import numpy as np

from mprrl.infra import run_store
from mprrl.report.tables import FEW_SEEDS, RULE, SCORES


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
