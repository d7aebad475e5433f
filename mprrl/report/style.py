"""How each method is drawn: one colour a method, told apart at a glance, and its marker by weight rule."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl.report.runs import PEER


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
    # the rows beyond the paper: a hue and marker per weight rule; the weighted-prior start (`_wps`) dark, solid,
    # the pooled start light, long-dashed; no rule shares a paper row's colour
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
