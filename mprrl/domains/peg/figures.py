"""The peg's own figures and tables of stage 05: what only a peg-in-hole task has.

results(cfg, runs, results_dir) is the domain's `results` (domain.py): it writes into results_dir
  waypoints_<case>.png     the H actions decoded from each prior's mean z, from the product prior and from
                           the trained mprrl_adaptive policy (checkpoint.pt, else the run store's policy.pt), as
                           waypoints of the commanded peg tip (xy, z, yaw) on one initial state (reset seed
                           plots.waypoint_seed); waypoints.csv the points
  weights_by_misalignment.csv  adaptive-weight methods' task weights against the peg's yaw misalignment
                           (from the runs' replay buffers in checkpoint.pt)
and returns {case: markdown lines} for results.md. A figure or table whose inputs are missing is skipped with a
warning naming the file; nothing here stops the stage. gates_figures(cfg, results_dir), the domain's figures of
stage 03b, draws the yaw oracle's table (oracle.py): yaw_oracle.png, yaw_oracle.csv.

runs: stage 05's {(case, method): [Run]} of the complete runs (run.seed, run.dir, run.progress, run.evals,
run.acting_checkpoint()), every checkpoint.pt already checked against its digest.
"""
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import torch

from mprrl.domains.peg import oracle, shapes as shapes_lib
from mprrl import loading
from mprrl.methods import METHODS
from mprrl.domains.peg.env import TIP_OFFSET, YAW_OFFSET, PegInHoleEnv
from mprrl.infra import artifacts, layout
from mprrl import config
from mprrl.learners import nets, rollout, sac

ADAPTIVE_POLICY = "mprrl_adaptive"  # whose trained policy joins the waypoint figure
MISALIGNMENT_BINS_DEG = [0, 5, 10, 20, 180]  # |yaw offset to the nearest aligned angle of the target|
PRIOR_COLOURS = ("#e6550d", "#31a354", "#756bb1")  # the waypoint figure's priors, in the case's order
AGREE_MM = 1.0  # sources whose xyz waypoints all lie within this (mm) are drawn as one path


def results(cfg, runs, results_dir):
    """Draw the waypoint figures and the weights-by-misalignment table; {case: markdown lines}."""
    results_dir = Path(results_dir)
    waypoints_drawn = waypoint_figures(cfg, runs, results_dir)
    misalignment = misalignment_tables(cfg, runs, results_dir)
    return {case: misalignment_markdown(cfg, case, misalignment.get(case, {}))
            + ([f"![{case} waypoints](waypoints_{case}.png)", ""] if case in waypoints_drawn else [])
            for case in cfg.cases}


# ----------------------------------------------------------------------------------------------
# Helpers: the runs' checkpoints, warnings, markdown cells
# ----------------------------------------------------------------------------------------------
def checkpoints(runs, case, method):
    """checkpoint.pt paths of the complete runs of a method of a case that have one, in seed order."""
    return [r.dir / layout.CHECKPOINT for r in sorted(runs.get((case, method), []), key=lambda r: r.seed)
            if (r.dir / layout.CHECKPOINT).exists()]


def first_policy_state(runs, case, method):
    """The policy state_dict of the method's first complete seed that can act (stage 05's Run.acting_checkpoint:
    its checkpoint.pt, else the run store's policy.pt), else None."""
    for r in sorted(runs.get((case, method), []), key=lambda r: r.seed):
        checkpoint = r.acting_checkpoint()
        if checkpoint is not None:
            return checkpoint["agent"]["policy"]
    return None


def warn_skipped(what, why):
    print(f"WARNING: {what} skipped: {why}", file=sys.stderr)


def cell(value):
    """A markdown cell: a float with 2 decimals ("-" if NaN), anything else as text."""
    if isinstance(value, float):
        return f"{value:.2f}" if np.isfinite(value) else "-"
    return str(value)


# ----------------------------------------------------------------------------------------------
# The 10-waypoint figure
# ----------------------------------------------------------------------------------------------
def waypoint_figures(cfg, runs, results_dir):
    """waypoints_<case>.png for every case with a skill model, waypoints.csv; returns the drawn cases."""
    rows, drawn = [], []
    for case in cfg.cases:
        skill_path = layout.skills_dir(cfg, case) / layout.SKILL_MODEL
        if not skill_path.exists():
            warn_skipped(f"waypoints_{case}.png",
                         f"no skill model {skill_path} (made by {artifacts.MADE_BY['skills']})")
            continue
        rows += waypoint_figure(cfg, case, loading.skill_model(skill_path), runs, results_dir)
        drawn.append(case)
    if rows:
        artifacts.save_csv(results_dir / "waypoints.csv", pd.DataFrame(rows))
    return drawn


def initial_state(cfg, case):
    """The observation after the target env's reset(seed=plots.waypoint_seed): the figure's one state."""
    env = PegInHoleEnv(case, **cfg.env)
    obs, _ = env.reset(seed=cfg.plots.waypoint_seed)
    env.close()
    return obs


def decoded_skills(cfg, case, model, runs, obs):
    """{source: the H actions [H, 8] decoded from its mean z at obs (a closed-loop decoder: as if the state stayed
    obs)}: each prior, the pooled prior, the
    product prior with uniform weights (an episode's start: the discriminator needs a transition) and
    the trained mprrl_adaptive policy (its first complete seed) when there is one."""
    obs_t = torch.as_tensor(obs, dtype=torch.float32)[None]
    with torch.no_grad():
        gaussians = {name: model["priors"][name](obs_t) for name in model["priors"]}  # name -> (mean, log_std)
        shapes = list(model["prior_shapes"])
        z = {s: gaussians[s][0] for s in shapes}
        if "pooled" in gaussians:
            z["pooled (SPiRL)"] = gaussians["pooled"][0]
        uniform = torch.full((1, len(shapes)), 1.0 / len(shapes))
        z["multi-prior (uniform w)"] = sac.product_prior(torch.stack([gaussians[s][0] for s in shapes], 1),
                                                         torch.stack([gaussians[s][1] for s in shapes], 1),
                                                         uniform)[0]
        state = first_policy_state(runs, case, ADAPTIVE_POLICY)
        if state is not None:
            z[f"{ADAPTIVE_POLICY} policy"] = rollout.policy_from_state(state, flat=False)(obs_t)[0]
        states = obs_t[:, None].expand(-1, model["horizon"], -1)  # closed loop: the plan at this one state
        return {name: model["vae"].decode(zz, states)[0].numpy() for name, zz in z.items()}


def waypoint_figure(cfg, case, model, runs, results_dir):
    """Draw waypoints_<case>.png; returns its points as rows (case, source, waypoint, x/y/z_mm, yaw_deg).

    Waypoints of the commanded peg tip in the hole's frame: each action moves the equilibrium pose by
    a[:3] * max_step_xyz (metres) and its yaw by a[3] * max_step_yaw (radians)."""
    obs = initial_state(cfg, case)
    start, yaw0 = obs[TIP_OFFSET].astype(float), float(obs[YAW_OFFSET])
    rows = []
    for name, a in decoded_skills(cfg, case, model, runs, obs).items():
        path = np.vstack([start, start + np.cumsum(a[:, :3] * cfg.env.max_step_xyz, axis=0)]) * 1000  # mm
        yaw = np.degrees(np.concatenate([[yaw0], yaw0 + np.cumsum(a[:, 3] * cfg.env.max_step_yaw)]))
        rows += [dict(case=case, source=name, waypoint=k, x_mm=x, y_mm=y, z_mm=zz, yaw_deg=yy)
                 for k, ((x, y, zz), yy) in enumerate(zip(path, yaw))]
    draw_waypoints(cfg, case, pd.DataFrame(rows), results_dir)
    return rows


def source_styles(sources):
    """Line styles of the waypoint figure's sources: the priors (in order), pooled, multi-prior, the policy."""
    styles, prior_colours = {}, iter(PRIOR_COLOURS)
    policy = dict(color="#3182bd", linestyle=":", linewidth=2.2, marker="s")
    for name in sources:
        styles[name] = (dict(color="#636363", linestyle="--") if name.startswith("pooled") else
                        dict(color="#08306b", linewidth=2.6) if name.startswith("multi-prior") else
                        policy if name.endswith(" policy") else dict(color=next(prior_colours, "#bdbdbd")))
    return {name: dict(linewidth=1.5, marker="o", markersize=3.5) | style for name, style in styles.items()}


def draw_waypoints(cfg, case, points, results_dir):
    """waypoints_<case>.png from the case's waypoint rows: the commanded yaw first and widest, where the
    sources differ; then the tip's path seen from above and its height, one line for all sources where
    they agree (every source's xyz within AGREE_MM: the decoder moves the tip the same way whatever the
    prior, and turns it differently)."""
    sources = list(dict.fromkeys(points.source))
    by_source = {name: points[points.source == name].sort_values("waypoint") for name in sources}
    xyz = np.stack([by_source[n][["x_mm", "y_mm", "z_mm"]].to_numpy() for n in sources])  # [source, k, 3]
    spread_mm = float(np.linalg.norm(xyz.max(0) - xyz.min(0), axis=-1).max())
    yaw_spread = float(np.ptp([by_source[name].yaw_deg.iloc[-1] for name in sources]))
    agree = spread_mm < AGREE_MM
    styles = source_styles(sources)
    fig, (ax_yaw, ax_xy, ax_z) = plt.subplots(1, 3, figsize=(17, 5),
                                              gridspec_kw=dict(width_ratios=[1.5, 1, 0.8]))
    for name in sources:
        yaw = by_source[name].yaw_deg.to_numpy()
        ax_yaw.plot(by_source[name].waypoint, yaw, label=f"{name}: turns {yaw[-1] - yaw[0]:+.1f} deg",
                    **styles[name])
    draw_aligned_yaws(cfg, case, ax_yaw)
    ax_yaw.set_title(f"commanded yaw: the sources end {yaw_spread:.0f} deg apart "
                     f"(red: {case} aligned)", fontsize=10)
    paths = {"all sources (mean)": xyz.mean(0)} if agree else {name: xyz[i] for i, name in enumerate(sources)}
    shared = dict(color="black", linewidth=1.8, marker="o", markersize=3.5)
    for name, path in paths.items():
        style = shared if agree else styles[name]
        ax_xy.plot(path[:, 0], path[:, 1], **style, label=name if agree else None)
        ax_z.plot(np.arange(len(path)), path[:, 2], **style)
    start = xyz[0, 0]
    draw_hole_top_view(cfg, case, ax_xy, start, [p[:, :2] for p in paths.values()], horizon=xyz.shape[1] - 1)
    ax_z.axhline(0, color="red", linewidth=1)
    ax_z.set(xlabel="waypoint", ylabel="z offset to hole rim (mm)", title="height above the rim")
    for ax in (ax_yaw, ax_xy, ax_z):
        ax.grid(alpha=0.3)
    ax_yaw.legend(fontsize=8, loc="best", title="decoded from", title_fontsize=8)
    ax_xy.legend(fontsize=8, loc="lower left")
    where = (f"every source's xyz waypoints lie within {spread_mm:.2f} mm of each other (drawn as one line): "
             f"where the priors differ is how they turn the peg" if agree else
             f"the sources' xyz waypoints differ by up to {spread_mm:.1f} mm")
    yaw0 = np.radians(by_source[sources[0]].yaw_deg.iloc[0])
    fig.suptitle(f"{case} target, one initial state (reset seed {cfg.plots.waypoint_seed}, tip "
                 f"{np.linalg.norm(start[:2]):.1f} mm off the axis, yaw offset {yaw0:+.2f} rad): the decoder "
                 f"applied to each prior's mean z\n{where}; multi-prior = the product prior argmin_q "
                 f"sum_i w_i KL(q||p_i) with uniform weights (episode start)", fontsize=9)
    fig.tight_layout()
    artifacts.save_figure(Path(results_dir) / f"waypoints_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)


def draw_hole_top_view(cfg, case, ax, start, paths_xy, horizon):
    """The hole's opening, its centre and the tip's start (mm); framed so the opening's edge is visible."""
    outline = 1000 * shapes_lib.polygon(shapes_lib.sides(case, cfg.env.circle_sides),
                                        shapes_lib.hole_inradius(case, cfg.env))
    ax.fill(outline[:, 0], outline[:, 1], facecolor="#fee0d2", edgecolor="red", linewidth=1, label="hole opening")
    ax.plot(0, 0, marker="o", color="red", markersize=8, linestyle="none", label="hole centre")
    ax.plot(*start[:2], marker="*", color="black", markersize=13, linestyle="none",
            label="peg tip start", zorder=5)
    xy = np.vstack([outline] + paths_xy)
    centre, half = (xy.max(0) + xy.min(0)) / 2, max(1.0, 0.6 * (xy.max(0) - xy.min(0)).max())
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set(xlabel="x offset to hole (mm)", ylabel="y offset to hole (mm)", aspect="equal",
           title=f"{case}: {horizon} decoded waypoints (top view)")


def draw_aligned_yaws(cfg, case, ax):
    """The target's aligned yaws (k * symmetry), the nearest below and above the curves included."""
    symmetry = 360 / shapes_lib.sides(case, cfg.env.circle_sides)
    lo, hi = ax.get_ylim()
    k_lo, k_hi = int(np.floor(lo / symmetry)), int(np.ceil(hi / symmetry))
    for k in range(k_lo, k_hi + 1):
        ax.axhline(k * symmetry, color="red", linewidth=1, linestyle="--")
    ax.set_ylim(k_lo * symmetry - 0.05 * symmetry, k_hi * symmetry + 0.05 * symmetry)
    ax.set(xlabel="waypoint", ylabel="yaw offset to hole (deg)",
           title=f"commanded yaw (red: {case} aligned, every {symmetry:g} deg)")


# ----------------------------------------------------------------------------------------------
# Adaptive weights against yaw misalignment
# ----------------------------------------------------------------------------------------------
def misalignment_tables(cfg, runs, results_dir):
    """{case: {method: rows}} for every configured adaptive-weight method with a checkpointed run;
    weights_by_misalignment.csv (case, group = method, the rows). Cases without one: a warning."""
    methods = [m for m in cfg.rl.methods if METHODS[m].weights == "adaptive"]
    tables = {}
    for case in cfg.cases:
        found = {m: weights_by_misalignment(cfg, case, paths)
                 for m in methods if (paths := checkpoints(runs, case, m))}
        if found:
            tables[case] = found
        else:
            warn_skipped(f"adaptive weights by yaw misalignment ({case})",
                         "no complete run of an adaptive-weight method with a checkpoint.pt")
    flat = [dict(case=case, group=method, **row) for case, found in tables.items()
            for method, rows in found.items() for row in rows]
    if flat:
        artifacts.save_csv(results_dir / "weights_by_misalignment.csv", pd.DataFrame(flat))
    return tables


def weights_by_misalignment(cfg, case, paths):
    """From the replay buffers of one method's runs (checkpoint `paths`): each skill transition stores
    the weights w used for it and the observation at its start. A skill whose weights are exactly
    uniform is the first of its episode (no transition seen yet) and is left out. Returns rows
    (misalignment bin, n, seeds, mean w per prior)."""
    priors = list(cfg.cases[case])
    replays = [loading.checkpoint(path)["buffer"]["data"] for path in paths]
    obs = np.concatenate([r["obs"].numpy() for r in replays])
    w = np.concatenate([r["w"].numpy() for r in replays])
    symmetry = 2 * np.pi / shapes_lib.sides(case, cfg.env.circle_sides)
    misalignment = np.degrees(np.abs((obs[:, YAW_OFFSET] + symmetry / 2) % symmetry - symmetry / 2))
    informed = ~np.all(np.isclose(w, 1.0 / len(priors), rtol=0, atol=1e-6), axis=1)
    rows = []
    for lo, hi in zip(MISALIGNMENT_BINS_DEG[:-1], MISALIGNMENT_BINS_DEG[1:]):
        mask = informed & (misalignment >= lo) & (misalignment < hi)
        label = f"{lo}-{hi}" if hi < MISALIGNMENT_BINS_DEG[-1] else f"{lo}+"
        rows.append(dict(misalignment_deg=label, n=int(mask.sum()), seeds=len(paths),
                         **{f"w_{p}": float(w[mask, i].mean()) if mask.any() else np.nan
                            for i, p in enumerate(priors)}))
    return rows


def misalignment_markdown(cfg, case, tables):
    """results.md lines: per adaptive-weight method, its weights by misalignment bin."""
    priors, lines = list(cfg.cases[case]), []
    for method, rows in tables.items():
        lines += [f"Task weights during RL ({method}, every seed's replay buffer, skills after an episode's "
                  f"first) against the peg's yaw misalignment at the skill's start (degrees to the nearest "
                  f"{case} alignment).", "",
                  "| misalignment (deg) | skills | " + " | ".join(f"w {p}" for p in priors) + " |",
                  "|---|---|" + "---|" * len(priors)]
        lines += [f"| {r['misalignment_deg']} | {r['n']} | " + " | ".join(cell(r[f'w_{p}']) for p in priors) + " |"
                  for r in rows]
        lines.append("")
    return lines


# ---- stage 03b: the yaw oracle's table (oracle.py) ----
def gates_figures(cfg, results_dir):
    """yaw_oracle.csv (every case's table) and yaw_oracle.png in results_dir; markdown lines: each case's best prior
    per raw-yaw bin, the privileged rule of mprrl_oracle_w."""
    tables = pd.concat([artifacts.read_csv(oracle.table_path(cfg, case), "03b_check_gates.py (make gates)")
                        for case in cfg.cases])
    artifacts.save_csv(results_dir / "yaw_oracle.csv", tables)
    yaw_oracle_figure(cfg, tables, results_dir / "yaw_oracle.png")
    lines = ["## The yaw oracle (mprrl_oracle_w's privileged weights)", "",
             f"Each prior alone on the target per {oracle.BIN_DEG}-degree bin of the initial raw yaw offset (peg to "
             f"hole), {cfg.gates.yaw_oracle_episodes} fixed episodes; the bin's best prior is the oracle's one-hot "
             "choice at that yaw (uniform where none succeeds). Figure: `yaw_oracle.png`.", ""]
    for case in cfg.cases:
        runs = []  # consecutive bins with one best prior, as [lo, hi, best]
        for lo, b in oracle.best_by_bin(tables[tables.case == case]).items():
            if runs and runs[-1][2] == b:
                runs[-1][1] = lo + oracle.BIN_DEG
            else:
                runs.append([lo, lo + oracle.BIN_DEG, b])
        lines += [f"**{case}** (raw yaw in degrees): " + ", ".join(f"[{lo}, {hi}) {b or 'uniform'}"
                                                               for lo, hi, b in runs), ""]
    return lines


def yaw_oracle_figure(cfg, table, path):
    """Per case, each source's success against the bin of the initial raw yaw (the own prior dashed, if measured)."""
    cases = list(dict.fromkeys(table.case))
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 3.2), layout="constrained", squeeze=False)
    for ax, case in zip(axes[0], cases):
        for source, r in table[table.case == case].groupby("source", sort=False):
            own = source == "own"
            ax.plot((r.yaw_lo_deg + r.yaw_hi_deg) / 2, r.success, marker="o", linestyle="--" if own else "-",
                    color="black" if own else None, label="own (oracle)" if own else f"{source} prior")
        ax.set(xlabel="initial raw yaw offset (deg)", ylabel="success", ylim=(-0.03, 1.03), xticks=range(-90, 91, 30),
               title=f"target {case}: each prior alone, per yaw bin of {oracle.BIN_DEG} deg")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    artifacts.save_figure(path, fig, dpi=cfg.plots.dpi)
    plt.close(fig)
