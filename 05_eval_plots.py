"""Stage 05: learning curves, the 10-waypoint figure and the results table, from stage 04's runs.

Reads every run artifacts_dir/rl/<case>/<method>/seed<k>/ of the configured cases, methods and seeds.
A run counts only when complete (its summary.json exists); missing or unfinished runs are listed as
warnings, in the table (n_seeds, "missing") and in the figure legends ("2/3 seeds", "no runs").

Headline: the deterministic policy (mean skill / mean action) on rl.eval_episodes fixed reset seeds
every rl.eval_period training episodes (stage 04's eval.csv), mean and POPULATION std (ddof=0) over
seeds. Beside it, the exploring policy's training episodes: per seed a trailing moving average over
plots.smooth_episodes episodes, then mean and std over seeds. Writes into results_dir:
  <case>_curves.png       eval success, training success, training return; every method, mean +- std
  eval_curves.csv, curves.csv  the plotted numbers
  waypoints_<case>.png    the H actions decoded from each prior's mean z and from the product prior, as
                          xy waypoints of the commanded peg tip (waypoints.csv holds the points)
  results.csv / .md       per case and method: eval success at the end, eval episodes to
                          plots.success_threshold, eval AUC; training success and episodes beside them
  diagnostics.csv         per case and method: final alpha, divergence, floor c, weighted KL, Q, weights
  prior_rollouts.csv      each prior alone on the target (high-level policy fixed at its mean)
  discriminator_on_target.csv  both discriminators on the target's expert demos (evaluation only)
  weights_by_misalignment.csv  adaptive-weight methods' weights against the peg's yaw misalignment
                          (from the runs' replay buffers in checkpoint.pt)
  rollout_<case>.gif      one panel per method: its deterministic policy (best seed's checkpoint.pt) on
                          the first evaluation episode's initial state, every plots.video_every-th step;
                          rollouts.csv holds each episode's seed, steps, return and success
  config.yaml             the resolved config
The peer curve: when bench/peer_sb3.py's runs exist (artifacts_dir/peer/<case>/sb3_sac/seed<k>/, made
by `make peer`), SB3's SAC is drawn and tabled as method `sb3_sac` beside the kit's `sac`.
"""
import io
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import pandas as pd
import torch
from PIL import Image, ImageDraw, ImageFont

from infra import artifacts, config
from learners import demo_data, nets, rollout, sac
from domains.peg import shapes as shapes_lib
from domains.peg.env import PegInHoleEnv

# Told apart in print: MPR-RL variants share blues and solid lines (product prior: dash-dot; dynamics
# discriminator: reds), SPiRL variants dashes, flat SAC dots.
STYLE = {
    "mprrl_adaptive": dict(color="#08306b", linestyle="-", marker="o"),
    "mprrl_hardmax": dict(color="#2171b5", linestyle="-", marker="s"),
    "mprrl_uniform": dict(color="#6baed6", linestyle="-", marker="^"),
    "mprrl_adaptive_pp": dict(color="#08306b", linestyle="-.", marker="o"),
    "mprrl_hardmax_pp": dict(color="#2171b5", linestyle="-.", marker="s"),
    "mprrl_uniform_pp": dict(color="#6baed6", linestyle="-.", marker="^"),
    "mprrl_adaptive_dyn": dict(color="#a50f15", linestyle="-", marker="o"),
    "mprrl_adaptive_dyn_pp": dict(color="#a50f15", linestyle="-.", marker="o"),
    "spirl": dict(color="#d94801", linestyle="--", marker="D"),
    "spirl_oracle": dict(color="#238b45", linestyle="--", marker="v"),
    "sac": dict(color="#525252", linestyle=":", marker="x"),
    "bc_sac": dict(color="#807dba", linestyle=":", marker="P"),
    "sb3_sac": dict(color="#e7298a", linestyle=":", marker="*"),
}
PEER = "sb3_sac"  # bench/peer_sb3.py: Stable-Baselines3's SAC with its defaults, the kit's `sac` beside it
FALLBACK_STYLE = dict(color="black", linestyle="-.", marker="*")


def trailing_mean(values, window):
    """Mean of the last `window` values up to and including each position (fewer at the start)."""
    return pd.Series(values, dtype=float).rolling(window, min_periods=1).mean().to_numpy()


def mean_std(values):
    """(mean, population std) of the finite values, NaN if there are none."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return (float(values.mean()), float(values.std(ddof=0))) if len(values) else (np.nan, np.nan)


def fmt(mean, std=None, digits=2):
    """A table cell: "mean ± std", or just the value without std; "-" for a missing (NaN) value."""
    if not np.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" if std is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def main():
    parser = config.make_parser(__doc__)
    args, cfg = config.from_cli(parser)
    torch.set_num_threads(cfg.torch_threads)
    results_dir = Path(cfg.results_dir)  # made by the first write: a stage that fails writes nothing
    runs, warnings = load_runs(cfg)
    runs.update(peer_runs(cfg))  # only where `make peer` ran
    curves, eval_curves = training_curves(cfg, runs), evaluation_curves(runs)
    for case in cfg.cases:
        plot_curves(cfg, case, runs, curves, eval_curves, results_dir)
    artifacts.save_csv(results_dir / "curves.csv", curves)
    artifacts.save_csv(results_dir / "eval_curves.csv", eval_curves)
    waypoints_drawn = figures_per_case(cfg, waypoint_figure, results_dir, "waypoints_{case}.png", "waypoints.csv")
    videos_drawn = figures_per_case(cfg, lambda cfg, case, out, rows: rollout_video(cfg, case, runs, out, rows),
                                    results_dir, "rollout_{case}.gif", "rollouts.csv")
    tables = {  # per-case evidence tables: name -> {case: rows}
        "priors": table_per_case(cfg, prior_rollouts, results_dir / "prior_rollouts.csv",
                                 "prior rollouts on {case}"),
        "target_d": table_per_case(cfg, discriminator_on_target, results_dir / "discriminator_on_target.csv",
                                   "discriminator on the {case} demos"),
        "misalignment": table_per_case(cfg, weights_by_misalignment, results_dir / "weights_by_misalignment.csv",
                                       "adaptive weights by yaw misalignment ({case})"),
    }
    table = results_table(cfg, runs, curves, eval_curves)
    artifacts.save_csv(results_dir / "results.csv", table)
    diagnostics = diagnostics_table(cfg, runs)
    artifacts.save_csv(results_dir / "diagnostics.csv", diagnostics)
    artifacts.save_config(cfg, results_dir)
    markdown = results_markdown(cfg, table, diagnostics, tables, waypoints_drawn, warnings, videos_drawn)
    print("\n" + markdown)
    artifacts.write_text(results_dir / "results.md", markdown)  # last: the Makefile's target
    print(f"wrote {results_dir}/: " + ", ".join(f"{c}_curves.png" for c in cfg.cases)
          + ", curves.csv, eval_curves.csv, results.csv, diagnostics.csv, results.md and the other tables")


# ----------------------------------------------------------------------------------------------
# Runs and curves
# ----------------------------------------------------------------------------------------------
def load_runs(cfg):
    """runs[(case, method)] = [(seed, progress df, eval df), ...] of the complete runs, and warnings
    naming the configured runs that are missing or incomplete (exits if there is no run at all)."""
    rl_dir, n_seeds = Path(cfg.artifacts_dir) / "rl", cfg.rl.seeds
    runs, warnings = {}, []
    for case in cfg.cases:
        for method in cfg.rl.methods:
            runs[case, method] = []
            for seed in range(n_seeds):
                run_dir = rl_dir / case / method / f"seed{seed}"
                if not (run_dir / "summary.json").exists():
                    state = "incomplete (no summary.json)" if run_dir.exists() else "missing"
                    warnings.append(f"{case}/{method}/seed{seed}: {state}")
                    continue
                if (run_dir / "checkpoint.pt").exists():  # read later (videos, weights): checked before any write
                    rollout.load_checkpoint(run_dir / "checkpoint.pt", verify_only=True)
                progress = pd.read_csv(run_dir / "progress.csv").sort_values("episode")
                runs[case, method].append((seed, progress, pd.read_csv(run_dir / "eval.csv")))
    if not any(runs.values()):
        artifacts.fail(f"no complete RL run under {rl_dir} (no summary.json for any configured "
                       f"case/method/seed); they are made by {artifacts.MADE_BY['rl']}; run that first "
                       f"(with the same --profile and artifacts_dir).")
    if warnings:
        print(f"\nWARNING: {len(warnings)} of {len(cfg.cases) * len(cfg.rl.methods) * n_seeds} configured "
              f"runs are not complete and are left out of the curves and table:", file=sys.stderr)
        for w in warnings:
            print(f"  - {w}", file=sys.stderr)
    return runs, warnings


def training_curves(cfg, runs):
    """Per seed a trailing average of return and success over the training episodes, then mean and
    population std over seeds per episode: case, method, episode, n_seeds, return_*, success_*."""
    rows, window = [], cfg.plots.smooth_episodes
    for (case, method), seed_runs in runs.items():
        per_seed = [pd.DataFrame({"episode": p["episode"].to_numpy(), "seed": seed,
                                  "return": trailing_mean(p["return"], window),
                                  "success": trailing_mean(p["success"].astype(float), window)})
                    for seed, p, _ in seed_runs]
        if per_seed:
            rows.append(over_seeds(pd.concat(per_seed), case, method, ("return", "success")))
    return pd.concat(rows, ignore_index=True)


def evaluation_curves(runs):
    """The deterministic policy's success and return at each evaluation point (episodes done = the
    eval row's episode + 1), mean and population std over seeds: case, method, episode, n_seeds, ..."""
    rows = []
    for (case, method), seed_runs in runs.items():
        per_seed = [pd.DataFrame({"episode": e["episode"].to_numpy() + 1, "seed": seed,
                                  "eval_success": e["eval_success_rate"].to_numpy(float),
                                  "eval_return": e["eval_return"].to_numpy(float)}) for seed, _, e in seed_runs]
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


def plot_curves(cfg, case, runs, curves, eval_curves, results_dir):
    """<case>_curves.png: the deterministic evaluation's success (the headline), then training
    success and return (moving averages), every method, mean +- std over seeds."""
    plots, n_seeds = cfg.plots, cfg.rl.seeds
    methods = list(cfg.rl.methods) + ([PEER] if (case, PEER) in runs else [])
    fig, (ax_eval, ax_succ, ax_ret) = plt.subplots(1, 3, figsize=(17, 4.5))
    panels = ((ax_eval, eval_curves, "eval_success"), (ax_succ, curves, "success"), (ax_ret, curves, "return"))
    for i, method in enumerate(methods):
        style = STYLE.get(method, FALLBACK_STYLE)
        n_done = len(runs[case, method])
        name = f"{method} (SB3 defaults)" if method == PEER else method
        label = name if n_done == n_seeds else (
            f"{name} (no runs)" if n_done == 0 else f"{name} ({n_done}/{n_seeds} seeds)")
        if n_done == 0:  # keep it in the legend so a missing method is never silently dropped
            ax_eval.plot([], [], label=label, **style)
            continue
        for ax, table, key in panels:
            c = table[(table.case == case) & (table.method == method)]
            x, mean, std = c.episode.to_numpy(), c[f"{key}_mean"].to_numpy(), c[f"{key}_std"].to_numpy()
            every = max(1, len(x) // 8)
            ax.plot(x, mean, markevery=(i * every // len(methods), every), markersize=5, linewidth=1.6,
                    label=label if ax is ax_eval else None, **style)
            ax.fill_between(x, mean - std, mean + std, color=style["color"], alpha=0.12, linewidth=0)
    ax_eval.set(xlabel="training episodes done", ylabel="success rate", ylim=(-0.03, 1.03),
                title=f"{case}: deterministic policy, {cfg.rl.eval_episodes} fixed episodes")
    ax_succ.set(xlabel="training episode", ylabel="success rate", ylim=(-0.03, 1.03),
                title=f"training episodes (moving avg {plots.smooth_episodes})")
    ax_ret.set(xlabel="training episode", ylabel="episode return",
               title=f"training return (moving avg {plots.smooth_episodes})")
    for ax in (ax_eval, ax_succ):
        ax.axhline(plots.success_threshold, color="0.6", linewidth=0.8, linestyle="-.")
    for ax in (ax_eval, ax_succ, ax_ret):
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    spread = "mean ± std over seeds (ddof=0)" if n_seeds > 1 else "1 seed: no spread"
    ax_ret.legend(*ax_eval.get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.02, 0.5),
                  fontsize=8, title=spread, title_fontsize=8)
    artifacts.save_figure(results_dir / f"{case}_curves.png", fig, dpi=plots.dpi)
    plt.close(fig)


def figures_per_case(cfg, draw, results_dir, figure, csv_name):
    """draw(cfg, case, results_dir, rows) for every case: it returns None, or why it could not draw
    (a warning naming `figure`); the rows it appended go to csv_name. Returns the drawn cases."""
    rows, drawn = [], []
    for case in cfg.cases:
        note = draw(cfg, case, results_dir, rows)
        if note:
            print(f"WARNING: {figure.format(case=case)} skipped: {note}", file=sys.stderr)
        else:
            drawn.append(case)
    if rows:
        artifacts.save_csv(results_dir / csv_name, pd.DataFrame(rows))
    return drawn


# ----------------------------------------------------------------------------------------------
# Tables
# ----------------------------------------------------------------------------------------------
def first_crossing(episodes, values, threshold):
    """The first episode count at which values >= threshold, NaN if never."""
    crossed = np.flatnonzero(np.asarray(values) >= threshold)
    return float(episodes[crossed[0]]) if len(crossed) else np.nan


def results_table(cfg, runs, curves, eval_curves):
    """Per case and method, led by the deterministic evaluation: success at the last evaluation and
    episodes to plots.success_threshold on the mean evaluation curve; training success beside it."""
    plots, rows = cfg.plots, []
    for (case, method), seed_runs in runs.items():
        final = [p["success"].astype(float).to_numpy()[-plots.final_episodes:].mean() for _, p, _ in seed_runs]
        last_eval = [e["eval_success_rate"].iloc[-1] for _, _, e in seed_runs]
        auc_eval = [e["eval_success_rate"].mean() for _, _, e in seed_runs]
        ev = eval_curves[(eval_curves.case == case) & (eval_curves.method == method)]
        c = curves[(curves.case == case) & (curves.method == method)]
        # training curve: count a crossing only once the trailing window is full (not a lucky first episode)
        window = min(plots.smooth_episodes, len(c))
        train_to = first_crossing(c.episode.to_numpy()[window - 1:] + 1, c.success_mean.to_numpy()[window - 1:],
                                  plots.success_threshold) if len(c) else np.nan
        eval_to = first_crossing(ev.episode.to_numpy(), ev.eval_success_mean.to_numpy(),
                                 plots.success_threshold) if len(ev) else np.nan
        rows.append(dict(
            case=case, method=method, n_seeds=len(seed_runs), seeds_configured=cfg.rl.seeds,
            missing_seeds=" ".join(str(s) for s in range(cfg.rl.seeds) if s not in {r[0] for r in seed_runs}),
            episodes=int(min(len(p) for _, p, _ in seed_runs)) if seed_runs else 0,
            **dict(zip(("eval_success_mean", "eval_success_std"), mean_std(last_eval))),
            eval_episodes_to_threshold=eval_to,
            **dict(zip(("eval_auc_mean", "eval_auc_std"), mean_std(auc_eval))),
            **dict(zip(("final_success_mean", "final_success_std"), mean_std(final))),
            train_episodes_to_threshold=train_to))
    return pd.DataFrame(rows)


def diagnostics_table(cfg, runs):
    """Per case and method, the learner over the last plots.final_episodes training episodes: alpha,
    the regularised divergence (the updates' batch mean), the floor c of the weighted KL, the weighted
    KL at the visited states, critic loss and Q; and the mean weight on each prior over all episodes."""
    rows = []
    for (case, method), seed_runs in runs.items():
        if not seed_runs:
            continue
        row = dict(case=case, method=method, n_seeds=len(seed_runs))
        for key in ("alpha", "divergence", "floor", "kl", "critic_loss", "q"):
            tail = [np.nanmean(p[key].to_numpy(float)[-cfg.plots.final_episodes:]) if key in p else np.nan
                    for _, p, _ in seed_runs]
            row.update(zip((f"final_{key}_mean", f"final_{key}_std"), mean_std(tail)))
        for shape in cfg.cases[case]:  # mean weight on each prior over all training episodes and seeds
            row[f"w_{shape}"] = mean_std([p[f"w_{shape}"].mean() for _, p, _ in seed_runs])[0]
        rows.append(row)
    return pd.DataFrame(rows)


def results_markdown(cfg, table, diagnostics, tables, waypoints_drawn, warnings, videos_drawn=()):
    """results.md: per case the results, the regulariser, what the priors do alone, what the
    discriminators say, the figures."""
    plots, thr = cfg.plots, f"{cfg.plots.success_threshold:.0%}"
    lines = [f"# Results (profile `{cfg.profile}`, {cfg.rl.seeds} seed(s) per method)", "",
             f"Mean ± std (ddof=0) over seeds. **Eval**: the deterministic policy (mean skill / mean action) on "
             f"{cfg.rl.eval_episodes} fixed reset seeds every {cfg.rl.eval_period} training episodes; episodes to "
             f"{thr} on the mean eval curve; eval AUC = mean over the evaluation points. Training success: the "
             f"exploring policy's last {plots.final_episodes} training episodes, and episodes to {thr} on its "
             f"moving average ({plots.smooth_episodes} episodes, window full).", ""]
    for case in cfg.cases:
        priors = list(cfg.cases[case])
        lines += [f"### case `{case}` (priors: {', '.join(priors)})", "",
                  f"| method | seeds | eval success (end) | eval episodes to {thr} | eval AUC | "
                  f"training success (end) | training episodes to {thr} |", "|---|---|---|---|---|---|---|"]
        for r in table[table.case == case].itertuples():
            if r.n_seeds == 0:
                lines.append(f"| {r.method} | 0/{r.seeds_configured} **missing** | - | - | - | - | - |")
                continue
            seeds = f"{r.n_seeds}/{r.seeds_configured}" + (f" (missing: {r.missing_seeds})" if r.missing_seeds else "")
            reached = lambda v: f"{int(v)}" if np.isfinite(v) else f"not reached ({r.episodes} ep.)"
            lines.append(f"| {r.method} | {seeds} | **{fmt(r.eval_success_mean, r.eval_success_std)}** | "
                         f"{reached(r.eval_episodes_to_threshold)} | {fmt(r.eval_auc_mean, r.eval_auc_std)} | "
                         f"{fmt(r.final_success_mean, r.final_success_std)} | {reached(r.train_episodes_to_threshold)} |")
        lines += ["", f"Learner, last {plots.final_episodes} training episodes: alpha (skill-space: weight of the "
                  f"divergence, tuned towards delta = {cfg.rl.target_divergence:g}; flat SAC: entropy weight), the "
                  f"regularised divergence D (weighted KL or KL to the product prior, batch mean), the floor c = "
                  f"sum_i w_i KL(pi*||p_i) of the weighted KL (0 for one prior), the weighted KL at the visited "
                  f"states, Q; mean weight on each prior over all training episodes.", "",
                  "| method | alpha | D | floor c | weighted KL | Q | " + " | ".join(f"w {p}" for p in priors) + " |",
                  "|---|---|---|---|---|---|" + "---|" * len(priors)]
        for r in diagnostics[diagnostics.case == case].to_dict("records"):
            cell = lambda key, d=2: fmt(r[f"final_{key}_mean"], r[f"final_{key}_std"], d)
            lines.append(f"| {r['method']} | {cell('alpha')} | {cell('divergence', 1)} | {cell('floor', 1)} | "
                         f"{cell('kl', 1)} | {cell('q', 1)} | " + " | ".join(fmt(r[f"w_{p}"]) for p in priors) + " |")
        lines.append("")
        lines += markdown_evidence(cfg, case, tables)
        lines += [f"![{case} learning curves]({case}_curves.png)", ""]
        if case in waypoints_drawn:
            lines += [f"![{case} waypoints](waypoints_{case}.png)", ""]
        if case in videos_drawn:
            lines += [f"![{case} rollouts](rollout_{case}.gif)", ""]
    if warnings:
        lines += [f"Runs not complete ({len(warnings)}): " + ", ".join(warnings), ""]
    return "\n".join(lines)


def markdown_rows(rows, columns):
    """A markdown table of dict rows: columns = [(header, key or formatter)]."""
    cell = lambda r, k: k(r) if callable(k) else (fmt(r[k]) if isinstance(r[k], float) else str(r[k]))
    return ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns),
            *("| " + " | ".join(cell(r, k) for _, k in columns) + " |" for r in rows), ""]


def markdown_evidence(cfg, case, tables):
    """The per-case evidence tables of results.md (those whose inputs exist)."""
    priors, lines = list(cfg.cases[case]), []
    if case in tables["priors"]:
        lines += [f"What the priors do alone on {case}: the high-level policy fixed at each prior's mean skill, "
                  f"{cfg.plots.prior_rollout_episodes} fixed episodes each. Where a non-target prior alone inserts as "
                  f"often as the methods, this case does not test transfer.", ""]
        lines += markdown_rows(tables["priors"][case], [("prior", "prior"), ("episodes", "episodes"),
                                                        ("success", "success_rate"), ("mean return", "mean_return")])
    if case in tables["target_d"]:
        for kind, rows in tables["target_d"][case].items():
            lines += [f"Discriminator `{kind}` on the {case} expert's demos (never used for training): mean "
                      f"softmax, and the share of transitions whose argmax (hard-max) is each prior.", ""]
            lines += markdown_rows(rows, [("transitions", "transitions"), ("n", "n")]
                                   + [(f"softmax {p}", f"softmax_{p}") for p in priors]
                                   + [(f"argmax {p}", f"argmax_{p}") for p in priors])
    if case in tables["misalignment"]:
        for method, rows in tables["misalignment"][case].items():
            lines += [f"Task weights during RL ({method}, every seed's replay buffer, skills after an episode's "
                      f"first) against the peg's yaw misalignment at the skill's start (degrees to the nearest "
                      f"{case} alignment).", ""]
            lines += markdown_rows(rows, [("misalignment (deg)", "misalignment_deg"), ("skills", "n")]
                                   + [(f"w {p}", f"w_{p}") for p in priors])
    return lines


def table_per_case(cfg, make_rows, csv_path, what):
    """{case: rows} of make_rows(cfg, case) for every case that has its inputs, saved as one CSV with a
    case column; a case whose make_rows returns a string (what is missing) is skipped with a warning.
    Rows may be grouped ({group: rows}, e.g. per discriminator); the CSV then has a `group` column."""
    tables = {case: make_rows(cfg, case) for case in cfg.cases}
    for case, found in tables.items():
        if isinstance(found, str):
            print(f"WARNING: {what.format(case=case)} skipped: {found}", file=sys.stderr)
    tables = {case: found for case, found in tables.items() if not isinstance(found, str)}
    flat = [dict(case=c, **({} if g is None else {"group": g}), **row) for c, found in tables.items()
            for g, rows in (found.items() if isinstance(found, dict) else [(None, found)]) for row in rows]
    if flat:
        artifacts.save_csv(csv_path, pd.DataFrame(flat))
    return tables


def prior_rollouts(cfg, case):
    """Each prior shape's prior, the pooled prior and the target's own (oracle) prior rolled out on the
    target: rows (prior, episodes, success_rate, mean_return), or what is missing."""
    skills = Path(cfg.artifacts_dir) / "skills"
    paths = {"case": skills / case / "skill_model.pt", "oracle": skills / f"oracle_{case}" / "skill_model.pt"}
    for path in paths.values():
        if not path.exists():
            return f"no {path} (made by {artifacts.MADE_BY['skills']})"
    models = {k: nets.load_skill_model(p) for k, p in paths.items()}
    sources = [(name, models["case"]) for name in [*cfg.cases[case], "pooled"]] + [(case, models["oracle"])]
    env, rows = PegInHoleEnv(case, **cfg.env), []
    seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.plots.prior_rollout_episodes)  # the eval seeds and more
    for name, model in sources:
        vae, prior = model["vae"], model["priors"][name]
        act = torch.no_grad()(lambda obs: vae.decode(prior(torch.as_tensor(obs)[None])[0])[0].numpy())
        results = [rollout.episode(env, act, seed) for seed in seeds]  # the high-level policy at the prior's mean
        label = f"{name} (oracle)" if name == case else name
        rows.append(dict(prior=label, episodes=len(seeds),
                         success_rate=float(np.mean([r["success"] for r in results])),
                         mean_return=float(np.mean([r["return"] for r in results]))))
    env.close()
    return rows


def discriminator_on_target(cfg, case):
    """Both discriminators' softmax on the target shape's expert transitions: {"demos" | "dynamics":
    rows for all, in contact and free space (transitions, n, softmax_<prior>, argmax_<prior>)}, or a
    string saying what is missing. Only reads the target's demos to evaluate D; nothing is trained here."""
    out = {}
    for kind, folder in (("demos", case), ("dynamics", f"{case}_dynamics")):
        disc_path = Path(cfg.artifacts_dir) / "discriminator" / folder / "discriminator.pt"
        demo_path = demo_data.demo_path(cfg, case)
        for path, stage in ((disc_path, "discriminator"), (demo_path, "demos")):
            if not path.exists():
                return f"no {path} (made by {artifacts.MADE_BY[stage]})"
        out[kind] = discriminator_rows(cfg, case, *nets.load_discriminator(disc_path))
    return out


def discriminator_rows(cfg, case, disc, priors):
    demo = demo_data.load_demos(cfg, case)
    obs, act, nobs = (torch.as_tensor(demo[k], dtype=torch.float32) for k in ("obs", "actions", "next_obs"))
    with torch.no_grad():
        probs = torch.softmax(disc(obs, act, nobs), dim=-1).numpy()
    contact = demo_data.in_contact(demo["obs"], demo["next_obs"], cfg.discriminator.contact_threshold)
    rows = []
    for name, mask in (("all", np.ones(len(probs), bool)), ("in contact", contact), ("free space", ~contact)):
        if not mask.any():
            continue
        picked = np.bincount(probs[mask].argmax(1), minlength=len(priors)) / mask.sum()
        rows.append(dict(transitions=name, n=int(mask.sum()),
                         **{f"softmax_{p}": float(probs[mask, i].mean()) for i, p in enumerate(priors)},
                         **{f"argmax_{p}": float(picked[i]) for i, p in enumerate(priors)}))
    return rows


def waypoint_figure(cfg, case, results_dir, rows):
    """Draw waypoints_<case>.png and append its points to `rows`; return None, or why it could not."""
    skill_path = Path(cfg.artifacts_dir) / "skills" / case / "skill_model.pt"
    if not skill_path.exists():
        return f"no skill model {skill_path} (made by {artifacts.MADE_BY['skills']})"
    env = PegInHoleEnv(case, **cfg.env)
    obs, _ = env.reset(seed=cfg.plots.waypoint_seed)
    env.close()
    model = nets.load_skill_model(skill_path)
    obs_t = torch.as_tensor(obs, dtype=torch.float32)[None]

    with torch.no_grad():
        gaussians = {name: model["priors"][name](obs_t) for name in model["priors"]}  # name -> (mean, log_std)
        shapes = list(model["prior_shapes"])
        z = {s: gaussians[s][0] for s in shapes}
        if "pooled" in gaussians:
            z["pooled (SPiRL)"] = gaussians["pooled"][0]
        # At an episode's start the weights are uniform (the discriminator needs a transition).
        uniform = torch.full((len(shapes),), 1.0 / len(shapes))
        z["multi-prior (uniform w)"] = sac.product_prior(torch.stack([gaussians[s][0] for s in shapes], 1),
                                                         torch.stack([gaussians[s][1] for s in shapes], 1),
                                                         uniform[None])[0]
        policy_z = adaptive_policy_mean(cfg, case, obs_t)
        if policy_z is not None:
            z["mprrl_adaptive policy"] = policy_z
        actions = {name: model["vae"].decode(zz)[0].numpy() for name, zz in z.items()}  # [H, 8]

    # Waypoints of the commanded peg tip in the hole's frame: obs[14:17] is the tip's offset to the hole
    # rim centre, each action moves the equilibrium pose by a[:3] * max_step_xyz (metres) and its yaw
    # by a[3] * max_step_yaw (radians; obs[17] is the peg's yaw offset to the hole).
    start = obs[14:17].astype(float)
    fig, (ax_xy, ax_z, ax_yaw) = plt.subplots(1, 3, figsize=(17, 5), gridspec_kw=dict(width_ratios=[1.1, 1, 1]))
    styles = dict(zip(shapes, ({"color": c} for c in ("#e6550d", "#31a354", "#756bb1"))))
    styles["pooled (SPiRL)"] = dict(color="#636363", linestyle="--")
    styles["multi-prior (uniform w)"] = dict(color="#08306b", linewidth=2.6)
    styles["mprrl_adaptive policy"] = dict(color="#3182bd", linestyle=":", linewidth=2.2, marker="s")
    paths_xy = []
    for name, a in actions.items():
        path = np.vstack([start, start + np.cumsum(a[:, :3] * cfg.env.max_step_xyz, axis=0)]) * 1000  # mm
        yaw = np.degrees(np.concatenate([[obs[17]], obs[17] + np.cumsum(a[:, 3] * cfg.env.max_step_yaw)]))
        rows += [dict(case=case, source=name, waypoint=k, x_mm=x, y_mm=y, z_mm=zz, yaw_deg=yy)
                 for k, ((x, y, zz), yy) in enumerate(zip(path, yaw))]
        st = dict(linewidth=1.5, marker="o", markersize=3.5) | styles.get(name, {})
        ax_xy.plot(path[:, 0], path[:, 1], label=name, **st)
        paths_xy.append(path[:, :2])
        ax_z.plot(np.arange(len(path)), path[:, 2], **st)
        ax_yaw.plot(np.arange(len(path)), yaw, **st)
    outline = 1000 * shapes_lib.polygon(shapes_lib.sides(case, cfg.env.circle_sides),
                                        shapes_lib.hole_inradius(case, cfg.env))
    ax_xy.fill(outline[:, 0], outline[:, 1], facecolor="#fee0d2", edgecolor="red", linewidth=1, label="hole opening")
    ax_xy.plot(0, 0, marker="o", color="red", markersize=8, linestyle="none", label="hole centre")
    ax_xy.plot(*(start[:2] * 1000), marker="*", color="black", markersize=13, linestyle="none",
               label="peg tip start", zorder=5)
    # frame the waypoints and the whole opening, so the hole's edge is visible
    xy = np.vstack([outline] + paths_xy)
    centre, half = (xy.max(0) + xy.min(0)) / 2, max(1.0, 0.6 * (xy.max(0) - xy.min(0)).max())
    ax_xy.set_xlim(centre[0] - half, centre[0] + half)
    ax_xy.set_ylim(centre[1] - half, centre[1] + half)
    ax_xy.set(xlabel="x offset to hole (mm)", ylabel="y offset to hole (mm)", aspect="equal",
              title=f"{case}: {len(a)} decoded waypoints (top view)")
    ax_z.axhline(0, color="red", linewidth=1)
    ax_z.set(xlabel="waypoint", ylabel="z offset to hole rim (mm)", title="height above the rim")
    # the target's aligned yaws (k * symmetry), the nearest below and above the curves included
    symmetry = 360 / shapes_lib.sides(case, cfg.env.circle_sides)
    lo, hi = ax_yaw.get_ylim()
    k_lo, k_hi = int(np.floor(lo / symmetry)), int(np.ceil(hi / symmetry))
    for k in range(k_lo, k_hi + 1):
        ax_yaw.axhline(k * symmetry, color="red", linewidth=1, linestyle="--")
    ax_yaw.set_ylim(k_lo * symmetry - 0.05 * symmetry, k_hi * symmetry + 0.05 * symmetry)
    ax_yaw.set(xlabel="waypoint", ylabel="yaw offset to hole (deg)",
               title=f"commanded yaw (red: {case} aligned, every {symmetry:g} deg)")
    for ax in (ax_xy, ax_z, ax_yaw):
        ax.grid(alpha=0.3)
    ax_xy.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(f"{case} target, one initial state (reset seed {cfg.plots.waypoint_seed}, tip "
                 f"{1000 * np.linalg.norm(start[:2]):.1f} mm off the axis, yaw offset {obs[17]:+.2f} rad)\n"
                 f"the decoder applied to each prior's mean z; multi-prior = the product prior argmin_q sum_i w_i KL(q||p_i) "
                 f"with uniform weights (episode start)", fontsize=9)
    fig.tight_layout()
    artifacts.save_figure(results_dir / f"waypoints_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    return None


def adaptive_checkpoints(cfg, case, method="mprrl_adaptive"):
    """checkpoint.pt paths of the complete runs of a method of a case, in seed order."""
    run_root = Path(cfg.artifacts_dir) / "rl" / case / method
    return [d / "checkpoint.pt" for d in sorted(run_root.glob("seed*"))
            if (d / "summary.json").exists() and (d / "checkpoint.pt").exists()]


def adaptive_policy_mean(cfg, case, obs_t):
    """Mean z of the trained mprrl_adaptive policy (the first complete seed) at obs, or None."""
    paths = adaptive_checkpoints(cfg, case)
    if not paths:
        return None
    return rollout.policy_from_state(rollout.load_checkpoint(paths[0])["agent"]["policy"], flat=False)(obs_t)[0]


MISALIGNMENT_BINS_DEG = [0, 5, 10, 20, 180]  # |yaw offset to the nearest aligned angle of the target|


def weights_by_misalignment(cfg, case):
    """The adaptive weights the agent saw against how far its peg was from a yaw alignment, for every
    configured method with adaptive weights: {method: rows}, or a string if there is no such run."""
    methods = [m for m in cfg.rl.methods if config.METHODS[m]["weights"] == "adaptive"]
    found = {m: rows for m in methods if (rows := method_weights_by_misalignment(cfg, case, m)) is not None}
    return found or "no complete run of an adaptive-weight method with a checkpoint.pt"


def method_weights_by_misalignment(cfg, case, method):
    """From the replay buffers of the complete runs of `method`: each skill transition stores the
    weights w used for it and the observation at its start (obs[17] = yaw offset to the hole). A
    skill whose weights are exactly uniform is the first of its episode (no transition seen yet)
    and is left out. Returns rows (misalignment bin, n, mean w per prior), or None without a run."""
    paths = adaptive_checkpoints(cfg, case, method)
    if not paths:
        return None
    priors = list(cfg.cases[case])
    replays = [rollout.load_checkpoint(path)["buffer"]["data"] for path in paths]
    obs = np.concatenate([r["obs"].numpy() for r in replays])
    w = np.concatenate([r["w"].numpy() for r in replays])
    symmetry = 2 * np.pi / shapes_lib.sides(case, cfg.env.circle_sides)
    misalignment = np.degrees(np.abs((obs[:, 17] + symmetry / 2) % symmetry - symmetry / 2))
    informed = ~np.all(np.isclose(w, 1.0 / len(priors), rtol=0, atol=1e-6), axis=1)
    rows = []
    for lo, hi in zip(MISALIGNMENT_BINS_DEG[:-1], MISALIGNMENT_BINS_DEG[1:]):
        mask = informed & (misalignment >= lo) & (misalignment < hi)
        label = f"{lo}-{hi}" if hi < MISALIGNMENT_BINS_DEG[-1] else f"{lo}+"
        rows.append(dict(misalignment_deg=label, n=int(mask.sum()), seeds=len(paths),
                         **{f"w_{p}": float(w[mask, i].mean()) if mask.any() else np.nan
                            for i, p in enumerate(priors)}))
    return rows

# ----------------------------------------------------------------------------------------------
# The peer curve and the rollout videos
# ----------------------------------------------------------------------------------------------
def peer_runs(cfg):
    """{(case, "sb3_sac"): [(seed, progress, evals)]} of the complete peer runs (bench/peer_sb3.py,
    `make peer`): artifacts_dir/peer/<case>/sb3_sac/seed<k>/ with summary.json, stage 04's tables."""
    found = {}
    for case in cfg.cases:
        run_dirs = [(k, Path(cfg.artifacts_dir) / "peer" / case / PEER / f"seed{k}") for k in range(cfg.rl.seeds)]
        seed_runs = [(k, pd.read_csv(d / "progress.csv").sort_values("episode"), pd.read_csv(d / "eval.csv"))
                     for k, d in run_dirs if (d / "summary.json").exists()]
        if seed_runs:
            found[case, PEER] = seed_runs
    return found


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


def rollout_video(cfg, case, runs, results_dir, rows):
    """Draw rollout_<case>.gif, one panel per method of rl.methods, and append a row per method to
    `rows`; return None, or why it could not.

    Each method's best complete seed (last evaluation's success rate, then return) is rebuilt from its
    checkpoint.pt (rollout.deterministic_actor) and run from the initial state of the first evaluation
    episode (artifacts.eval_reset_seeds): stage 04's evaluation episode. A frame every
    plots.video_every steps and the last; a method that finishes early holds its last frame; played
    in real time (env.metadata render_fps)."""
    every, width = cfg.plots.video_every, cfg.plots.video_width
    height = width * 3 // 4
    reset_seed = artifacts.eval_reset_seeds(cfg.seed, 1)[0]
    env = PegInHoleEnv(case, render_mode="rgb_array", **cfg.env)
    panels, skill_models = [], {}
    for method in cfg.rl.methods:
        evaluated = [r for r in runs.get((case, method), []) if len(r[2])]
        if not evaluated:
            continue
        last_eval = lambda r: (-r[2]["eval_success_rate"].iloc[-1], -r[2]["eval_return"].iloc[-1])
        seed = min(evaluated, key=last_eval)[0]  # ties: the lowest seed
        ckpt_path = Path(cfg.artifacts_dir) / "rl" / case / method / f"seed{seed}" / "checkpoint.pt"
        if not ckpt_path.exists():
            continue
        skill_model = None
        if config.METHODS[method]["learner"] == "skill":
            path = rollout.skill_model_path(cfg, case, method)
            if not path.exists():
                print(f"WARNING: rollout of {case}/{method} skipped: no {path}", file=sys.stderr)
                continue
            if path not in skill_models:
                skill_models[path] = nets.load_skill_model(path)
            skill_model = skill_models[path]
        act = rollout.deterministic_actor(rollout.load_checkpoint(ckpt_path), method, skill_model)
        shots = []

        def grab(t, info):
            if t % every == 0:
                shots.append((t, env.render(width, height)))
        ep = rollout.episode(env, act, reset_seed, on_step=grab)
        if shots[-1][0] != ep["steps"]:
            shots.append((ep["steps"], env.render(width, height)))  # the episode's last state
        outcome = ((f"inserted, step {ep['steps']}", "green") if ep["success"] else
                   (f"not inserted (depth {1000 * ep['insertion_depth']:.0f} mm)", "red"))
        text = lambda t: [(f"{method} (seed {seed})", "black"), (f"step {t}", "black")] + \
            ([outcome] if t == ep["steps"] else [])
        panels.append([label_frame(Image.fromarray(img), text(t)) for t, img in shots])
        rows.append(dict(case=case, method=method, seed=seed, reset_seed=reset_seed, steps=ep["steps"],
                         success=ep["success"], insertion_depth=ep["insertion_depth"], episode_return=ep["return"],
                         frames=len(shots)))
    env.close()
    if not panels:
        return "no complete RL run with a checkpoint.pt"
    cols = min(4, len(panels))
    grid = [Image.new("RGB", (cols * width, -(-len(panels) // cols) * height), "white")
            for _ in range(max(map(len, panels)))]
    for i, frames in enumerate(panels):
        for j, tile in enumerate(grid):
            tile.paste(frames[min(j, len(frames) - 1)], ((i % cols) * width, (i // cols) * height))
    duration = round(1000 * every / env.metadata["render_fps"])
    artifacts.write_bytes(results_dir / f"rollout_{case}.gif", gif_bytes(grid, duration))
    return None


if __name__ == "__main__":
    main()
