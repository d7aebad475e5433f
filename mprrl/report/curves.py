"""Learning curves: the training episodes' trailing means and the deterministic evaluations, over seeds, and the
<case>_curves.png figure."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import pandas as pd
import matplotlib.ticker

from mprrl.infra import artifacts
from mprrl.report.runs import methods_of
from mprrl.report.style import curve_label, style_of


ZOOM_TOP = 0.1  # a method whose mean eval success never exceeds this is "near 0" (plot_curves' zoomed panel)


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
