"""Stage 05: learning curves, the 10-waypoint figure and the results table, from stage 04's runs.

Reads every run artifacts_dir/rl/<case>/<method>/seed<k>/ of the configured cases, methods and seeds.
A run counts only when complete (its summary.json exists); missing or unfinished runs are listed as
warnings, in the table (n_seeds, "missing") and in the figure legends ("2/3 seeds", "no runs").

Curves: per seed, a trailing moving average of `return` and `success` over plots.smooth_episodes
episodes (fewer at the very start); then mean and POPULATION std (ddof=0) over the seeds at each episode.
Writes into results_dir:
  <case>_curves.png       two panels (return, success rate) against episodes, every method, mean +- std
  curves.csv              the plotted numbers: case, method, episode, n_seeds, return_mean/std, success_mean/std
  waypoints_<case>.png    the H actions decoded from each prior's mean z and from the multi-prior, as xy
                          waypoints of the commanded peg tip, with the hole (needs stage 02's skill model;
                          skipped with a warning otherwise); waypoints.csv holds the plotted points
  results.csv / .md       per case and method: final success rate, last eval success rate, episodes to
                          plots.success_threshold, area under the success curve (results.md written last)
  diagnostics.csv         per case and method: final alpha and weighted KL, mean weight on each prior
                          (also a table in results.md)
  discriminator_on_target.csv  per case: D's mean softmax and argmax shares on the target's expert demos
                          (evaluation only; skipped with a warning without stages 01 and 03)
  weights_by_misalignment.csv  per case: mprrl_adaptive's weights against the peg's yaw misalignment
                          (from the runs' replay buffers in checkpoint.pt)
  config.yaml             the resolved config
"""
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import pandas as pd
import torch

from common import artifacts, config, demo_data, nets
from common import shapes as shapes_lib
from common.env import PegInHoleEnv

# The seven methods of SPEC section 1, used if the rl section does not list them (yet).
METHODS = ["mprrl_adaptive", "mprrl_hardmax", "mprrl_uniform", "spirl", "spirl_oracle", "sac", "bc_sac"]
# Told apart in print: MPR-RL variants share blues and solid lines, SPiRL variants dashes, flat SAC dots.
STYLE = {
    "mprrl_adaptive": dict(color="#08306b", linestyle="-", marker="o"),
    "mprrl_hardmax": dict(color="#2171b5", linestyle="-", marker="s"),
    "mprrl_uniform": dict(color="#6baed6", linestyle="-", marker="^"),
    "spirl": dict(color="#d94801", linestyle="--", marker="D"),
    "spirl_oracle": dict(color="#238b45", linestyle="--", marker="v"),
    "sac": dict(color="#525252", linestyle=":", marker="x"),
    "bc_sac": dict(color="#807dba", linestyle=":", marker="P"),
}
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
    rl_cfg = cfg.get("rl", {})  # read defensively: the rl section may not declare these yet
    methods = list(rl_cfg.get("methods", METHODS))
    n_seeds = int(rl_cfg.get("seeds", 3))
    plots = cfg.plots
    rl_dir = Path(cfg.artifacts_dir) / "rl"
    results_dir = Path(cfg.results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)

    # ---- find the complete runs; list what is missing ----
    runs, warnings = {}, []  # runs[(case, method)] = [(seed, progress df, eval df or None), ...]
    for case in cfg.cases:
        for method in methods:
            runs[case, method] = []
            for seed in range(n_seeds):
                run_dir = rl_dir / case / method / f"seed{seed}"
                if not (run_dir / "summary.json").exists():
                    state = "incomplete (no summary.json)" if run_dir.exists() else "missing"
                    warnings.append(f"{case}/{method}/seed{seed}: {state}")
                    continue
                progress = pd.read_csv(run_dir / "progress.csv").sort_values("episode")
                eval_path = run_dir / "eval.csv"
                evals = pd.read_csv(eval_path) if eval_path.exists() else None
                runs[case, method].append((seed, progress, evals))
    if not any(runs.values()):
        artifacts.fail(f"no complete RL run under {rl_dir} (no summary.json for any configured "
                       f"case/method/seed); they are made by {artifacts.MADE_BY['rl']}; run that first "
                       f"(with the same --profile and artifacts_dir).")
    if warnings:
        print(f"\nWARNING: {len(warnings)} of {len(cfg.cases) * len(methods) * n_seeds} configured runs "
              f"are not complete and are left out of the curves and table:", file=sys.stderr)
        for w in warnings:
            print(f"  - {w}", file=sys.stderr)

    # ---- learning curves: per-seed trailing average, then mean and std over seeds per episode ----
    curve_rows = []
    for (case, method), seed_runs in runs.items():
        per_seed = [pd.DataFrame({"episode": p["episode"].to_numpy(), "seed": seed,
                                  "return": trailing_mean(p["return"], plots.smooth_episodes),
                                  "success": trailing_mean(p["success"].astype(float), plots.smooth_episodes)})
                    for seed, p, _ in seed_runs]
        if not per_seed:
            continue
        by_episode = pd.concat(per_seed).groupby("episode")
        curve = pd.DataFrame({
            "n_seeds": by_episode["seed"].count(),
            "return_mean": by_episode["return"].mean(), "return_std": by_episode["return"].std(ddof=0),
            "success_mean": by_episode["success"].mean(), "success_std": by_episode["success"].std(ddof=0),
        }).reset_index()
        curve.insert(0, "method", method)
        curve.insert(0, "case", case)
        curve_rows.append(curve)
    curves = pd.concat(curve_rows, ignore_index=True)

    for case in cfg.cases:
        fig, (ax_ret, ax_succ) = plt.subplots(1, 2, figsize=(12, 4.5))
        for i, method in enumerate(methods):
            style = STYLE.get(method, FALLBACK_STYLE)
            n_done = len(runs[case, method])
            label = method if n_done == n_seeds else (
                f"{method} (no runs)" if n_done == 0 else f"{method} ({n_done}/{n_seeds} seeds)")
            c = curves[(curves.case == case) & (curves.method == method)]
            if c.empty:  # keep it in the legend so a missing method is never silently dropped
                ax_succ.plot([], [], label=label, **style)
                continue
            x = c.episode.to_numpy()
            every = max(1, len(x) // 8)
            every = (i * every // len(methods), every)  # stagger the markers so they do not overlap
            for ax, key in ((ax_ret, "return"), (ax_succ, "success")):
                mean, std = c[f"{key}_mean"].to_numpy(), c[f"{key}_std"].to_numpy()
                ax.plot(x, mean, markevery=every, markersize=5, linewidth=1.6,
                        label=label if key == "success" else None, **style)
                ax.fill_between(x, mean - std, mean + std, color=style["color"], alpha=0.15, linewidth=0)
        ax_ret.set(xlabel="training episode", ylabel="episode return",
                   title=f"{case}: return (moving avg {plots.smooth_episodes} ep.)")
        ax_succ.set(xlabel="training episode", ylabel="success rate", ylim=(-0.03, 1.03),
                    title=f"{case}: success rate (moving avg {plots.smooth_episodes} ep.)")
        ax_succ.axhline(plots.success_threshold, color="0.6", linewidth=0.8, linestyle="-.")
        for ax in (ax_ret, ax_succ):
            ax.grid(alpha=0.3)
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        spread = "mean ± std over seeds (ddof=0)" if n_seeds > 1 else "1 seed: no spread"
        ax_succ.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=9, title=spread, title_fontsize=8)
        artifacts.save_figure(results_dir / f"{case}_curves.png", fig, dpi=plots.dpi)
        plt.close(fig)
    artifacts.save_csv(results_dir / "curves.csv", curves)

    # ---- the 10-waypoint figure: decoded skills of each prior and of the multi-prior, one state ----
    waypoint_rows, waypoints_drawn = [], []
    for case in cfg.cases:
        note = waypoint_figure(cfg, case, results_dir, waypoint_rows)
        if note:
            print(f"WARNING: waypoints_{case}.png skipped: {note}", file=sys.stderr)
        else:
            waypoints_drawn.append(case)
    if waypoint_rows:
        artifacts.save_csv(results_dir / "waypoints.csv", pd.DataFrame(waypoint_rows))

    # ---- what the discriminator says about the target's own expert demos (evaluation only), and the
    # ---- adaptive weights the agent saw against its yaw misalignment (from the replay buffers)
    target_d = table_per_case(cfg, discriminator_on_target, results_dir / "discriminator_on_target.csv",
                              "discriminator on the {case} demos")
    by_misalignment = table_per_case(cfg, weights_by_misalignment, results_dir / "weights_by_misalignment.csv",
                                     "adaptive weights by yaw misalignment ({case})")

    # ---- results table: per case and method ----
    rows = []
    for (case, method), seed_runs in runs.items():
        final = [p["success"].astype(float).to_numpy()[-plots.final_episodes:].mean() for _, p, _ in seed_runs]
        auc = [p["success"].astype(float).mean() for _, p, _ in seed_runs]
        last_eval = [e["eval_success_rate"].iloc[-1] if e is not None and len(e) else np.nan
                     for _, _, e in seed_runs]
        c = curves[(curves.case == case) & (curves.method == method)]
        reached = np.nan
        if len(c):
            # Count a crossing only once the trailing window is full, so a lucky first episode is not one.
            window = min(plots.smooth_episodes, len(c))
            crossed = np.flatnonzero(c.success_mean.to_numpy()[window - 1:] >= plots.success_threshold)
            reached = float(crossed[0] + window) if len(crossed) else np.nan  # episodes done at the crossing
        rows.append(dict(
            case=case, method=method, n_seeds=len(seed_runs), seeds_configured=n_seeds,
            missing_seeds=" ".join(str(s) for s in range(n_seeds) if s not in {r[0] for r in seed_runs}),
            episodes=int(min(len(p) for _, p, _ in seed_runs)) if seed_runs else 0,
            **dict(zip(("final_success_mean", "final_success_std"), mean_std(final))),
            **dict(zip(("eval_success_mean", "eval_success_std"), mean_std(last_eval))),
            episodes_to_threshold=reached, threshold_reached=bool(np.isfinite(reached)),
            **dict(zip(("auc_success_mean", "auc_success_std"), mean_std(auc))),
        ))
    table = pd.DataFrame(rows)
    artifacts.save_csv(results_dir / "results.csv", table)

    # ---- regulariser diagnostics: what the weights and alpha did (why a method learned or not) ----
    diag_rows = []
    for (case, method), seed_runs in runs.items():
        if not seed_runs:
            continue
        tail = lambda key: [p[key].to_numpy(float)[-plots.final_episodes:].mean() for _, p, _ in seed_runs]
        row = dict(case=case, method=method, n_seeds=len(seed_runs),
                   **dict(zip(("final_alpha_mean", "final_alpha_std"), mean_std(tail("alpha")))),
                   **dict(zip(("final_kl_mean", "final_kl_std"), mean_std(tail("kl")))))
        for shape in cfg.cases[case]:  # mean weight on each prior over all training episodes and seeds
            row[f"w_{shape}"] = mean_std([p[f"w_{shape}"].mean() for _, p, _ in seed_runs])[0]
        diag_rows.append(row)
    diagnostics = pd.DataFrame(diag_rows)
    artifacts.save_csv(results_dir / "diagnostics.csv", diagnostics)
    artifacts.save_config(cfg, results_dir)

    thr = f"{plots.success_threshold:.0%}"
    lines = [f"# Results (profile `{cfg.profile}`, {n_seeds} seed(s) per method)", "",
             f"Mean ± std (ddof=0) over seeds. Final success: last {plots.final_episodes} training episodes. "
             f"Episodes to {thr}: on the mean success curve (moving average of {plots.smooth_episodes} "
             f"episodes, window full). AUC: mean success over all training episodes.", ""]
    for case in cfg.cases:
        lines += [f"### case `{case}` (priors: {', '.join(cfg.cases[case])})", "",
                  f"| method | seeds | final success | last eval success | episodes to {thr} | AUC success |",
                  "|---|---|---|---|---|---|"]
        for r in table[table.case == case].itertuples():
            if r.n_seeds == 0:
                lines.append(f"| {r.method} | 0/{r.seeds_configured} **missing** | - | - | - | - |")
                continue
            seeds = f"{r.n_seeds}/{r.seeds_configured}" + (" (missing: " + r.missing_seeds + ")"
                                                             if r.missing_seeds else "")
            to_thr = f"{int(r.episodes_to_threshold)}" if r.threshold_reached else f"not reached ({r.episodes} ep.)"
            lines.append(f"| {r.method} | {seeds} | {fmt(r.final_success_mean, r.final_success_std)} | "
                         f"{fmt(r.eval_success_mean, r.eval_success_std)} | {to_thr} | "
                         f"{fmt(r.auc_success_mean, r.auc_success_std)} |")
        lines.append("")
        priors = list(cfg.cases[case])
        lines += [f"Regulariser, last {plots.final_episodes} training episodes: alpha (skill-space: KL "
                  f"weight, bounded by rl.max_alpha; flat SAC: entropy weight) and the weighted KL "
                  f"sum_i w_i KL(pi || p_i) in nats (target rl.target_divergence); mean weight on each "
                  f"prior over all training episodes.", "",
                  "| method | alpha | weighted KL | " + " | ".join(f"w {p}" for p in priors) + " |",
                  "|---|---|---|" + "---|" * len(priors)]
        for r in diagnostics[diagnostics.case == case].to_dict("records"):
            weights = " | ".join(fmt(r[f"w_{p}"]) for p in priors)
            lines.append(f"| {r['method']} | {fmt(r['final_alpha_mean'], r['final_alpha_std'])} | "
                         f"{fmt(r['final_kl_mean'], r['final_kl_std'], 1)} | {weights} |")
        lines.append("")
        if case in target_d:
            lines += [f"Discriminator D on the {case} expert's demos (never used for training; what the adaptive "
                      f"weights would be if the agent behaved like the {case} expert): mean softmax, and the "
                      f"share of transitions whose argmax (hard-max) is each prior.", "",
                      "| transitions | n | " + " | ".join(f"softmax {p}" for p in priors) + " | "
                      + " | ".join(f"argmax {p}" for p in priors) + " |",
                      "|---|---|" + "---|" * (2 * len(priors))]
            for r in target_d[case]:
                lines.append(f"| {r['transitions']} | {r['n']} | "
                             + " | ".join(fmt(r[f"softmax_{p}"]) for p in priors) + " | "
                             + " | ".join(fmt(r[f"argmax_{p}"]) for p in priors) + " |")
            lines.append("")
        if case in by_misalignment:
            lines += [f"Adaptive weights during RL (mprrl_adaptive, every seed's replay buffer, skills after "
                      f"an episode's first) against the peg's yaw misalignment at the skill's start (degrees "
                      f"to the nearest {case} alignment).", "",
                      "| misalignment (deg) | skills | " + " | ".join(f"w {p}" for p in priors) + " |",
                      "|---|---|" + "---|" * len(priors)]
            for r in by_misalignment[case]:
                lines.append(f"| {r['misalignment_deg']} | {r['n']} | " + " | ".join(fmt(r[f"w_{p}"]) for p in priors) + " |")
            lines.append("")
        lines += [f"![{case} learning curves]({case}_curves.png)", ""]
        if case in waypoints_drawn:
            lines += [f"![{case} waypoints](waypoints_{case}.png)", ""]
    if warnings:
        lines += [f"Runs not complete ({len(warnings)}): " + ", ".join(warnings), ""]
    markdown = "\n".join(lines)
    print("\n" + markdown)
    artifacts.write_text(results_dir / "results.md", markdown)  # last: the Makefile's target
    print(f"wrote {results_dir}/: " + ", ".join(f"{c}_curves.png" for c in cfg.cases)
          + ", curves.csv, results.csv, diagnostics.csv, results.md and the other tables")


def table_per_case(cfg, make_rows, csv_path, what):
    """{case: rows} of make_rows(cfg, case) for every case that has its inputs, saved as one CSV with a
    case column; a case whose make_rows returns a string (what is missing) is skipped with a warning."""
    tables = {case: make_rows(cfg, case) for case in cfg.cases}
    for case, found in tables.items():
        if isinstance(found, str):
            print(f"WARNING: {what.format(case=case)} skipped: {found}", file=sys.stderr)
    tables = {case: found for case, found in tables.items() if not isinstance(found, str)}
    if tables:
        artifacts.save_csv(csv_path, pd.DataFrame([dict(case=c, **row) for c, rows in tables.items() for row in rows]))
    return tables


def discriminator_on_target(cfg, case):
    """D's softmax on the target shape's expert transitions: rows for all, in contact and free space.

    Returns a list of dicts (transitions, n, softmax_<prior>, argmax_<prior>) or a string saying what
    is missing. Only reads the target's demos to evaluate D; nothing is trained on them here."""
    disc_path = Path(cfg.artifacts_dir) / "discriminator" / case / "discriminator.pt"
    demo_path = demo_data.demo_path(cfg, case)
    for path, stage in ((disc_path, "discriminator"), (demo_path, "demos")):
        if not path.exists():
            return f"no {path} (made by {artifacts.MADE_BY[stage]})"
    disc, priors = nets.load_discriminator(disc_path)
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


def multi_prior(means, log_stds, weights):
    """The Gaussian the regularizer pulls pi towards: argmin_q sum_i w_i KL(q || p_i) for diagonal p_i.

    means, log_stds [m, ..., nz], weights [m] summing to 1 -> (mean, log_std) [..., nz] with
    precision = sum_i w_i / std_i^2 and mean = sum_i w_i mu_i / std_i^2 / precision (per dimension)."""
    w = weights.reshape(-1, *([1] * (means.dim() - 1)))
    precisions = (-2 * log_stds).exp()
    precision = (w * precisions).sum(0)
    return (w * precisions * means).sum(0) / precision, -0.5 * precision.log()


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
        z["multi-prior (uniform w)"] = multi_prior(torch.stack([gaussians[s][0] for s in shapes]),
                                                   torch.stack([gaussians[s][1] for s in shapes]), uniform)[0]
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
                 f"the decoder applied to each prior's mean z; multi-prior = argmin_q sum_i w_i KL(q||p_i) "
                 f"with uniform weights (episode start)", fontsize=9)
    fig.tight_layout()
    artifacts.save_figure(results_dir / f"waypoints_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    return None


def adaptive_checkpoints(cfg, case):
    """checkpoint.pt paths of the complete mprrl_adaptive runs of a case, in seed order (stage 04's
    layout: ckpt["agent"] holds the learner's state_dicts, ckpt["buffer"]["data"] the replay fields)."""
    run_root = Path(cfg.artifacts_dir) / "rl" / case / "mprrl_adaptive"
    return [d / "checkpoint.pt" for d in sorted(run_root.glob("seed*"))
            if (d / "summary.json").exists() and (d / "checkpoint.pt").exists()]


def adaptive_policy_mean(cfg, case, obs_t):
    """Mean z of the trained mprrl_adaptive policy (the first complete seed) at obs, or None."""
    paths = adaptive_checkpoints(cfg, case)
    if not paths:
        return None
    state = artifacts.load_torch(paths[0])["agent"]["policy"]
    weights = [v for k, v in state.items() if k.endswith(".weight")]  # Linear layers in order
    policy = nets.GaussianMLP(weights[0].shape[1], weights[-1].shape[0] // 2, [w.shape[0] for w in weights[:-1]])
    policy.load_state_dict(state)
    return policy.eval()(obs_t)[0]


MISALIGNMENT_BINS_DEG = [0, 5, 10, 20, 180]  # |yaw offset to the nearest aligned angle of the target|


def weights_by_misalignment(cfg, case):
    """The adaptive weights the agent saw against how far its peg was from a yaw alignment.

    From the replay buffers of the complete mprrl_adaptive runs: each skill transition stores the
    weights w used for it and the observation at its start (obs[17] = yaw offset to the hole). A
    skill whose weights are exactly uniform is the first of its episode (no transition seen yet)
    and is left out. Returns rows (misalignment bin, n, mean w per prior) or a string if no run."""
    paths = adaptive_checkpoints(cfg, case)
    if not paths:
        return "no complete mprrl_adaptive run with a checkpoint.pt"
    priors = list(cfg.cases[case])
    replays = [artifacts.load_torch(path)["buffer"]["data"] for path in paths]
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

if __name__ == "__main__":
    main()
