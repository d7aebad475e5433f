"""The summary figure a reader looks at first, summary_intervals.png: per case, every row's final-success IQM with
its 95% stratified-bootstrap CI, grouped by family (in the style of rliable's plot_interval_estimates), and the
probability that each row beyond the paper improves on spirl and on mprrl_adaptive, with its 95% CI.

Both panels are drawn from the tables stage 05 writes (results.csv, improvement.csv), so the figure is remade
from them alone. P(row > reference) is read as 1 - P(reference > row) from improvement.csv: with ties counted 1/2
the two add up to 1 on every bootstrap draw, so its CI is [1 - hi, 1 - lo].
"""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)

import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt

from mprrl.infra import artifacts
from mprrl.methods import METHODS
from mprrl.report.style import style_of

PAPER_RULES = ("adaptive", "hardmax", "uniform")
REFERENCES = ("spirl", "mprrl_adaptive")  # P(row > reference) for the rows beyond the paper
FAMILIES = ("the paper's MPR-RL", "peers and baselines", "beyond the paper: pooled start",
            "beyond the paper: weighted-prior start")


def family(method):
    """The family a row is drawn in: the paper's rows, the peers (SPiRL, flat SAC, ASPiRe), and the rows beyond the
    paper by how the policy starts."""
    spec = METHODS.get(method)
    if spec is None or spec.priors != "per_task" or (method == "aspire"):
        return FAMILIES[1]
    if spec.start == "weighted_prior":
        return FAMILIES[3]
    return FAMILIES[0] if spec.weights in PAPER_RULES else FAMILIES[2]


def beyond_the_paper(method):
    return family(method) in FAMILIES[2:] or method == "aspire"


def label(method):
    spec = METHODS.get(method)
    return f"{method} (privileged)" if spec is not None and spec.weights == "oracle" else method


def ordered_rows(table):
    """The case's rows with a final success, by family then in the grid's order."""
    rows = table.dropna(subset=["eval_success_iqm"])
    return sorted(rows.itertuples(), key=lambda r: FAMILIES.index(family(r.method)))


def draw_intervals(ax, rows, styles):
    """rliable's plot_interval_estimates: a bar per row from its CI's low to high, a tick at the IQM; each family
    under a heading line of its own."""
    lines, y = [], 0
    for i, r in enumerate(rows):
        if i == 0 or family(r.method) != family(rows[i - 1].method):
            if i:
                ax.axhline(y - 0.5, color="gray", lw=0.6)
            lines.append(family(r.method))
            y += 1
        colour = styles.get(r.method, {}).get("color", "black")
        ax.barh(y, r.eval_success_iqm_hi - r.eval_success_iqm_lo, left=r.eval_success_iqm_lo, height=0.6,
                color=colour, alpha=0.75)
        ax.vlines(r.eval_success_iqm, y - 0.3, y + 0.3, color="black", lw=1.5)
        lines.append(label(r.method))
        y += 1
    ax.set_yticks(range(len(lines)), lines, fontsize=7)
    for tick in ax.get_yticklabels():
        if tick.get_text() in FAMILIES:
            tick.set_fontstyle("italic")
            tick.set_fontweight("bold")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(len(lines) - 0.5, -0.5)
    ax.set_xlabel("final success: IQM, 95% CI")
    ax.grid(axis="x", alpha=0.3)


def improvement_rows(improvement, case, methods):
    """[(row, reference, p, lo, hi)]: P(row > reference) of final success for the rows beyond the paper."""
    found = []
    for reference in REFERENCES:
        t = improvement[(improvement.case == case) & (improvement.score == "eval_success")
                        & (improvement.reference == reference)].set_index("other")
        found += [(m, reference, 1 - t.p[m], 1 - t.p_hi[m], 1 - t.p_lo[m]) for m in methods if m in t.index]
    return found


def draw_improvement(ax, rows):
    """P(row > reference) with its CI, one marker a reference; 0.5 is no ordering."""
    methods = list(dict.fromkeys(m for m, *_ in rows))
    markers = {"spirl": ("s", "#0072B2"), "mprrl_adaptive": ("o", "#D55E00")}
    for i, reference in enumerate(REFERENCES):
        marker, colour = markers[reference]
        picked = [r for r in rows if r[1] == reference]
        ys = [methods.index(m) + (i - 0.5) * 0.3 for m, *_ in picked]
        ax.errorbar([p for _, _, p, _, _ in picked], ys,
                    xerr=[[p - lo for _, _, p, lo, _ in picked], [hi - p for _, _, p, _, hi in picked]],
                    fmt=marker, color=colour, ms=4, lw=1, capsize=2, label=f"P(row > {reference})")
    ax.axvline(0.5, color="gray", ls="--", lw=0.8)
    ax.set_yticks(range(len(methods)), [label(m) for m in methods], fontsize=7)
    ax.set_xlim(-0.02, 1.02)
    ax.invert_yaxis()
    ax.set_xlabel("probability of improvement, 95% CI (0.5: no ordering)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, frameon=False)


def plot_summary(cfg, results, improvement, path):
    """summary_intervals.png: a row of two panels per case (the intervals, the improvement of the rows beyond the
    paper). Rows absent from the tables are left out; a case without them is skipped."""
    cases = [c for c in cfg.cases if (results.case == c).any()]
    if not cases:
        return None
    styles = style_of(list(dict.fromkeys(results.method)))
    n_rows = max(len(results[results.case == c]) for c in cases)
    fig, axes = plt.subplots(len(cases), 2, figsize=(11, 0.3 * (n_rows + 4) * len(cases) + 1.6), squeeze=False,
                             gridspec_kw={"width_ratios": [1.2, 1]})
    for (ax_i, ax_p), case in zip(axes, cases):
        rows = ordered_rows(results[results.case == case])
        draw_intervals(ax_i, rows, styles)
        ax_i.set_title(f"{cfg.domain}, case {case}: every row ({cfg.rl.seeds} seeds)", fontsize=9)
        beyond = [r.method for r in rows if beyond_the_paper(r.method)]
        draw_improvement(ax_p, improvement_rows(improvement, case, beyond))
        ax_p.set_title(f"case {case}: the rows beyond the paper against spirl and mprrl_adaptive", fontsize=9)
    fig.tight_layout()
    artifacts.save_figure(path, fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    return path
