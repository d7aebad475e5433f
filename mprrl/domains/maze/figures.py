"""The maze's own figures of stages 03b and 05: paths through the gates, which is what only a maze shows.

gates_figures(cfg, results_dir) is the domain's `gates_figures` (domain.py, stage 03b); it writes into results_dir
  family.png               one panel per maze of env.layouts (walls, open and shut gates, goal, task starts) and,
                           per case, the target maze with the paths of the scripted region switch, of each single
                           prior maze's expert (they stall at a gate the target shuts) and, if the case's skill
                           model exists, of the learned priors' region switch (G4's policy)
results(cfg, runs, results_dir) is the domain's `results` (stage 05); it writes
  trajectories_<case>.png  each method's deterministic policy (best seed) on the first evaluation episode;
                           trajectories.csv the points
  weights_<case>.png       mprrl_adaptive's path coloured by each prior's task weight, the weights stage 04
                           computes (the discriminator on the last skill's transitions, uniform for the first);
                           weights_along_trajectory.csv the weights per step
and returns {case: markdown lines} for results.md. A figure whose inputs are missing is skipped with a warning
naming the file; nothing here stops the stage.

runs: stage 05's {(case, method): [run]} of the complete runs (run.seed, run.dir, run.progress, run.evals), every
checkpoint.pt already checked against its digest.
"""
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Circle, Patch, Rectangle

from mprrl import loading
from mprrl import methods
from mprrl.domains.maze import domain as maze, expert as ex, layouts
from mprrl.domains.maze.env import SUCCESS_RADIUS, MazeEnv
from mprrl.infra import artifacts, layout
from mprrl.methods import METHODS
from mprrl.learners import rollout, weights
from mprrl.report.runs import best_seed

FAMILY_EPISODES = 3            # episodes per source in family.png: the first fixed evaluation reset seeds
WEIGHTS_METHOD = "mprrl_adaptive"  # whose weights along the way weights_<case>.png shows
PANEL = 3.3                    # inches per maze panel's width (an 11 x 7 maze: ~2.1 high)
MAX_COLUMNS = 4                # trajectories_<case>.png: methods per row
# cell colours: a shut gate is a wall of its own colour so that the mazes of the family are told apart at a glance
FREE, WALL = (0.93, 0.93, 0.89), (0.43, 0.31, 0.20)
OPEN_GATE, SHUT_GATE, START = (0.70, 0.90, 0.66), (0.62, 0.10, 0.12), (0.80, 0.88, 0.97)
PRIOR_COLOURS = ("#e6550d", "#31a354", "#756bb1", "#636363")


# ----------------------------------------------------------------------------------------------
# Helpers: warnings, the maze drawn in PointMaze's coordinates, one episode's path
# ----------------------------------------------------------------------------------------------
def warn_skipped(what, why):
    print(f"WARNING: {what} skipped: {why}", file=sys.stderr)


def maze_image(env):
    """RGB [rows, cols, 3] of env's grid: walls, free cells, the task start column and every gate open or shut."""
    c, grid = env.cfg, np.asarray(env.grid)
    img = np.where(grid[..., None] == 1, np.array(WALL), np.array(FREE))
    img[1:-1, c.start_column] = START
    for r, col in layouts.gate_cells(c.wall_columns, c.gate_rows):
        img[r, col] = OPEN_GATE if grid[r, col] == 0 else SHUT_GATE
    return img


def draw_maze(ax, env, title=""):
    """The maze in PointMaze's metres (1-m cells centred on the origin): paths are plotted as the ball's x, y."""
    rows, cols = len(env.grid), len(env.grid[0])
    ax.imshow(maze_image(env), extent=(-cols / 2, cols / 2, -rows / 2, rows / 2), origin="upper",
              interpolation="nearest")
    ax.add_patch(Circle(env.goal_xy, SUCCESS_RADIUS, facecolor=(0.86, 0.27, 0.24, 0.35), edgecolor="red"))
    ax.set(xlim=(-cols / 2, cols / 2), ylim=(-rows / 2, rows / 2), aspect="equal", xticks=[], yticks=[])
    ax.set_title(title, fontsize=8)


def mark_cells(ax, env, cells, **style):
    """Outline cells (row, col), e.g. the gates that differ between a case's prior mazes (D's near side)."""
    for cell in cells:
        x, y = env.cell_xy(cell)
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, **style))


def draw_path(ax, points, success, **style):
    """A path with its start (open circle) and its end (filled circle if it reached the goal, a cross if not)."""
    line, = ax.plot(points[:, 0], points[:, 1], **(dict(linewidth=1.2) | style))
    colour = line.get_color()
    ax.plot(*points[0], marker="o", markersize=5, markerfacecolor="white", markeredgecolor=colour, zorder=5)
    ax.plot(*points[-1], marker="o" if success else "X", markersize=6, color=colour, zorder=5)
    return line


def trajectory(env, act, reset_seed):
    """rollout.episode with the ball's x, y after the reset and after every action: (points [n, 2], stats)."""
    points = []
    ep = rollout.episode(env, act, reset_seed, on_step=lambda t, info: points.append(env.data.qpos[:2].copy()))
    return np.array(points), ep


def expert_actor(agent, reset_seed):
    """A scripted policy as rollout.episode's actor (one action a call), its noise drawn from
    default_rng(reset_seed) as check_family draws it: the figure's episodes are the gate table's kind."""
    agent.reset(np.random.default_rng(reset_seed))
    act = lambda obs, k: agent.act(obs)
    act.horizon = 1
    return act


def legend_handles():
    return [Patch(color=OPEN_GATE, label="open gate"), Patch(color=SHUT_GATE, label="shut gate"),
            Patch(color=START, label="task starts"), Patch(facecolor=(0.86, 0.27, 0.24, 0.35), edgecolor="red",
                                                          label="goal (success disc)"),
            Patch(fill=False, edgecolor="gold", linewidth=1.5, label="gate that differs between a case's priors")]


# ----------------------------------------------------------------------------------------------
# Stage 03b: the family and the region switch
# ----------------------------------------------------------------------------------------------
def gates_figures(cfg, results_dir):
    """Draw family.png; the markdown lines for gates.md. The gate table says how often the region switch and
    the single experts succeed; the figure says where the single experts stall (at the target's shut gates)."""
    results_dir, seeds = Path(results_dir), artifacts.eval_reset_seeds(cfg.seed, FAMILY_EPISODES)
    names, cases = list(cfg.env.layouts), list(cfg.cases)
    width = PANEL * max(len(names), 2 * len(cases))
    fig = plt.figure(figsize=(width, 0.64 * width / len(names) + 0.9 * width / len(cases)), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[0.64 / len(names), 0.9 / len(cases)])
    for ax, name in zip(np.atleast_1d(top.subplots(1, len(names))), names):
        env = MazeEnv(name, cfg.env)
        draw_maze(ax, env, f"maze {name} {tuple(cfg.env.layouts[name])}")
        env.close()
    top.legend(handles=legend_handles(), loc="outside lower center", ncol=5, fontsize=8)
    top.suptitle("the family: gates (U1, L1, U2, L2), 1 = open", fontsize=9)
    for ax, case in zip(np.atleast_1d(bottom.subplots(1, len(cases))), cases):
        case_panel(cfg, case, ax, seeds)
    bottom.suptitle(f"per case, on the target: {len(seeds)} episodes of each source from the first fixed "
                    f"evaluation reset seeds; open circle = start, filled = goal reached, cross = not", fontsize=9)
    artifacts.save_figure(results_dir / "family.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    return [f"The family (top: each maze, gates (U1, L1, U2, L2)) and, per case, {len(seeds)} episodes of each "
            f"source from the first fixed evaluation reset seeds: the scripted region switch, each prior maze's "
            f"expert alone, and the learned priors' region switch (G4) where the skill model exists.", "",
            "![the maze family and the region switch](family.png)", ""]


def case_sources(cfg, case, env):
    """[(label, style, actor factory reset_seed -> act)] of a case's panel: the scripted region switch, each prior
    maze's expert alone, and the learned priors' switch (if the skill model exists, else a warning)."""
    priors, switch = list(cfg.cases[case]), maze.region_switch(cfg.env, case, cfg.cases[case])
    sources = [(f"{p}'s expert", dict(color=PRIOR_COLOURS[i % len(PRIOR_COLOURS)], alpha=0.8),
                lambda seed, p=p: expert_actor(ex.layout_expert(env, p, cfg.demos), seed))
               for i, p in enumerate(priors)]
    if switch is None:
        return sources
    west, east, column = switch
    sources.insert(0, (f"scripted switch {west} | col {column} | {east}", dict(color="black", linewidth=2.0),
                       lambda seed: expert_actor(ex.switched_expert(env, west, east, column, cfg.demos), seed)))
    path = layout.skills_dir(cfg, case) / layout.SKILL_MODEL
    if not path.exists():
        warn_skipped(f"family.png's learned region switch ({case})",
                     f"no skill model {path} (made by {artifacts.MADE_BY['skills']})")
        return sources
    model = loading.skill_model(path)
    choose = lambda obs: west if env.cell_of(obs[:2])[1] < column else east  # as domain.gates (G4)
    sources.append((f"learned priors {west} | col {column} | {east}",
                    dict(color="#3182bd", linestyle="--", linewidth=1.8),
                    lambda seed: rollout.prior_actor(model, choose)))
    return sources


def case_panel(cfg, case, ax, seeds):
    """The target maze with every source's paths, the switch column dotted and the differing gates outlined."""
    env = MazeEnv(case, cfg.env)
    switch = maze.region_switch(cfg.env, case, cfg.cases[case])
    draw_maze(ax, env, f"case {case}: target {case}, priors {', '.join(cfg.cases[case])}"
              + ("" if switch else " (no prior matches a wall column: no region switch)"))
    mark_cells(ax, env, maze.differing_gates(cfg.env, cfg.cases[case]), edgecolor="gold", linewidth=1.5)
    if switch:
        ax.axvline(switch[2] - len(env.grid[0]) / 2, color="0.3", linestyle=":", linewidth=1)
    for label, style, make_actor in case_sources(cfg, case, env):
        results = [trajectory(env, make_actor(seed), seed) for seed in seeds]
        wins = sum(ep["success"] for _, ep in results)
        for k, (points, ep) in enumerate(results):
            name = f"{label}: {wins}/{len(seeds)}" if k == 0 else None
            draw_path(ax, points, ep["success"], label=name, **style)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, title="source: goal reached",
              title_fontsize=7)
    env.close()


# ----------------------------------------------------------------------------------------------
# Stage 05: the methods' paths, and the task weights along one
# ----------------------------------------------------------------------------------------------
def results(cfg, runs, results_dir):
    """Draw trajectories_<case>.png and weights_<case>.png with their CSVs; {case: markdown lines}."""
    results_dir = Path(results_dir)
    paths = trajectory_figures(cfg, runs, results_dir)
    weighted = weight_figures(cfg, runs, results_dir)
    return {case: trajectory_markdown(case, paths.get(case)) + weights_markdown(cfg, case, weighted.get(case))
            for case in cfg.cases}


def method_actor(cfg, case, method, run, skill_models):
    """The deterministic policy of a run (stage 04's evaluation policy), rebuilt from its checkpoint.pt; or a
    string naming the missing file. skill_models caches the skill models by path (several methods share one)."""
    checkpoint = run.dir / layout.CHECKPOINT
    if not checkpoint.exists():
        return f"no {checkpoint} (made by {artifacts.MADE_BY['rl']})"
    skill_model = None
    if METHODS[method].learner == "skill":
        path = methods.skill_model_path(cfg, case, method)
        if not path.exists():
            return f"no skill model {path} (made by {artifacts.MADE_BY['skills']})"
        if path not in skill_models:
            skill_models[path] = loading.skill_model(path)
        skill_model = skill_models[path]
    return rollout.deterministic_actor(loading.checkpoint(checkpoint), methods.METHODS[method], skill_model,
                                       methods.weighted_prior_rule(cfg, case, method))


def method_paths(cfg, case, runs, env, reset_seed):
    """[(method, seed, points, episode stats)] of every configured method with a usable best run."""
    found, skill_models = [], {}
    for method in cfg.rl.methods:
        run = best_seed(runs.get((case, method), []))
        if run is None:  # stage 05 lists the missing runs already
            continue
        act = method_actor(cfg, case, method, run, skill_models)
        if isinstance(act, str):
            warn_skipped(f"trajectories_{case}.png's {method} panel", act)
            continue
        found.append((method, run.seed, *trajectory(env, act, reset_seed)))
    return found


def trajectory_figures(cfg, runs, results_dir):
    """trajectories_<case>.png and trajectories.csv; {case: [(method, seed, success, steps, end cell)]}."""
    reset_seed, rows, drawn = artifacts.eval_reset_seeds(cfg.seed, 1)[0], [], {}
    for case in cfg.cases:
        env = MazeEnv(case, cfg.env)
        found = method_paths(cfg, case, runs, env, reset_seed)
        if not found:
            warn_skipped(f"trajectories_{case}.png", "no method has a complete run with a checkpoint.pt")
        else:
            draw_trajectories(cfg, case, env, found, reset_seed, results_dir)
            drawn[case] = [(m, s, ep["success"], ep["steps"], env.cell_of(points[-1]))
                           for m, s, points, ep in found]
            rows += [dict(case=case, method=m, seed=s, reset_seed=reset_seed, step=t, x=x, y=y,
                          success=ep["success"]) for m, s, points, ep in found for t, (x, y) in enumerate(points)]
        env.close()
    if rows:
        artifacts.save_csv(results_dir / "trajectories.csv", pd.DataFrame(rows))
    return drawn


def draw_trajectories(cfg, case, env, found, reset_seed, results_dir):
    """One small panel per method, so that a method's path is never hidden under another's."""
    cols = min(MAX_COLUMNS, len(found))
    n_rows = -(-len(found) // cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(PANEL * cols, 0.75 * PANEL * n_rows), squeeze=False)
    for ax, (method, seed, points, ep) in zip(axes.flat, found):
        outcome = f"success, {ep['steps']} steps" if ep["success"] else f"no success ({ep['steps']} steps)"
        draw_maze(ax, env, f"{method} (seed {seed})\n{outcome}")
        ax.title.set_color("green" if ep["success"] else "red")
        draw_path(ax, points, ep["success"], color="#08306b")
    for ax in axes.flat[len(found):]:
        ax.axis("off")
    fig.suptitle(f"{case}: each method's deterministic policy (best seed), first evaluation episode (reset seed "
                 f"{reset_seed}); open circle = start", fontsize=9)
    fig.tight_layout()
    artifacts.save_figure(results_dir / f"trajectories_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)


def trajectory_markdown(case, found):
    if not found:
        return []
    lines = [f"Each method's deterministic policy (best seed) on the first evaluation episode of {case}: where it "
             f"ends tells a stall at a shut gate (cell in front of a wall column) from a detour.", "",
             "| method | seed | success | steps | end cell (row, col) |", "|---|---|---|---|---|"]
    lines += [f"| {m} | {s} | {'yes' if ok else 'no'} | {steps} | {end} |" for m, s, ok, steps, end in found]
    return lines + ["", f"![{case} trajectories](trajectories_{case}.png)", ""]


# ---- the task weights along one trajectory ----
def weighted_episode(env, act, discriminator, m, reset_seed):
    """Stage 04's deterministic skill episode with the weights it computes: uniform for the first skill, then
    weights.next_skill_weights on each skill's transitions for the next. The weights do not change the mean z,
    so the path is trajectories_<case>.png's. Returns rows (step, skill, x, y, w [m]): each point carries the
    weights in force for the skill that reached it (the start: the first skill's)."""
    obs, _ = env.reset(seed=reset_seed)
    w, mode = weights.uniform_weights(m), METHODS[WEIGHTS_METHOD].weights
    rows, t, skill, done, info = [dict(step=0, skill=0, x=obs[0], y=obs[1], w=w)], 0, 0, False, {}
    while not done:
        actions, skill_obs, skill_next = [], [], []
        for k in range(act.horizon):  # the skill; it ends early if the episode does
            skill_obs.append(obs)
            actions.append(act(obs, k))
            obs, _, terminated, truncated, info = env.step(actions[-1])
            skill_next.append(obs)
            t += 1
            rows.append(dict(step=t, skill=skill, x=obs[0], y=obs[1], w=w))
            if terminated or truncated:
                done = True
                break
        w = weights.next_skill_weights(discriminator, np.array(skill_obs), np.array(actions), np.array(skill_next),
                                       mode)
        skill += 1
    return rows, bool(info.get("success", False))


def weighted_trajectory(cfg, case, runs, reset_seed):
    """(seed, rows, success) of WEIGHTS_METHOD's best run on the first evaluation episode, or what is missing."""
    run = best_seed(runs.get((case, WEIGHTS_METHOD), []))
    if run is None:
        return f"no complete, evaluated {WEIGHTS_METHOD} run of {case}"
    disc_path = layout.discriminator_path(cfg, case, METHODS[WEIGHTS_METHOD].discriminator)
    if not disc_path.exists():
        return f"no discriminator {disc_path} (made by {artifacts.MADE_BY['discriminator']})"
    act = method_actor(cfg, case, WEIGHTS_METHOD, run, {})
    if isinstance(act, str):
        return act
    discriminator, shapes = loading.discriminator(disc_path)
    if list(shapes) != list(cfg.cases[case]):
        return f"{disc_path} has priors {shapes}, cases.{case} = {list(cfg.cases[case])}: rerun stage 03"
    env = MazeEnv(case, cfg.env)
    rows, success = weighted_episode(env, act, discriminator, len(shapes), reset_seed)
    env.close()
    return run.seed, rows, success


def weight_figures(cfg, runs, results_dir):
    """weights_<case>.png and weights_along_trajectory.csv; {case: (seed, rows, near a differing gate)} drawn."""
    reset_seed, drawn, table = artifacts.eval_reset_seeds(cfg.seed, 1)[0], {}, []
    for case in cfg.cases:
        found = weighted_trajectory(cfg, case, runs, reset_seed)
        if isinstance(found, str):
            warn_skipped(f"weights_{case}.png", found)
            continue
        seed, rows, success = found
        priors = list(cfg.cases[case])
        xy = np.array([[r["x"], r["y"]] for r in rows])
        near = maze.near_cells(xy, cfg.env, maze.differing_gates(cfg.env, priors))
        draw_weights(cfg, case, seed, reset_seed, rows, near, success, results_dir)
        drawn[case] = (seed, rows, near)
        table += [dict(case=case, method=WEIGHTS_METHOD, seed=seed, reset_seed=reset_seed, step=r["step"],
                       skill=r["skill"], x=r["x"], y=r["y"], near_differing_gate=bool(nr),
                       **{f"w_{p}": float(r["w"][i]) for i, p in enumerate(priors)}) for r, nr in zip(rows, near)]
    if table:
        artifacts.save_csv(results_dir / "weights_along_trajectory.csv", pd.DataFrame(table))
    return drawn


def draw_weights(cfg, case, seed, reset_seed, rows, near, success, results_dir):
    """One maze panel per prior, the path coloured by that prior's weight, and the weights against the step with
    the steps near a differing gate shaded: do the weights switch where the prior mazes' walls differ?"""
    priors, env = list(cfg.cases[case]), MazeEnv(case, cfg.env)
    xy, w = np.array([[r["x"], r["y"]] for r in rows]), np.array([r["w"] for r in rows])
    steps = np.array([r["step"] for r in rows])
    fig, axes = plt.subplots(1, len(priors) + 1, figsize=(PANEL * (len(priors) + 1), 0.8 * PANEL),
                             layout="constrained")
    for i, (ax, prior) in enumerate(zip(axes, priors)):
        draw_maze(ax, env, f"w_{prior} (weight of prior {prior})")
        mark_cells(ax, env, maze.differing_gates(cfg.env, priors), edgecolor="gold", linewidth=1.5)
        ax.plot(xy[:, 0], xy[:, 1], color="0.5", linewidth=0.6)
        dots = ax.scatter(xy[:, 0], xy[:, 1], c=w[:, i], cmap="viridis", vmin=0, vmax=1, s=9, zorder=4)
        ax.plot(*xy[0], marker="o", markersize=6, markerfacecolor="white", markeredgecolor="black", zorder=5)
    fig.colorbar(dots, ax=list(axes[:len(priors)]), fraction=0.02, pad=0.01, label="task weight")
    ax = axes[-1]
    for i, prior in enumerate(priors):
        ax.step(steps, w[:, i], where="post", color=PRIOR_COLOURS[i % len(PRIOR_COLOURS)], label=f"w_{prior}")
    ax.fill_between(steps, 0, 1, where=near, step="post", color="gold", alpha=0.3, label="near a differing gate")
    ax.set(xlabel="env step", ylabel="task weight", ylim=(-0.03, 1.03))
    ax.set_title("weights along the episode", fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle(f"{case}: {WEIGHTS_METHOD} (seed {seed}), first evaluation episode (reset seed {reset_seed}), "
                 f"{'success' if success else 'no success'}\na point's colour = the weight in force for its skill "
                 f"(the discriminator on the previous skill's transitions; uniform for the first); gold = gates "
                 f"that differ between the prior mazes", fontsize=8)
    artifacts.save_figure(results_dir / f"weights_{case}.png", fig, dpi=cfg.plots.dpi)
    plt.close(fig)
    env.close()


def weights_markdown(cfg, case, found):
    """results.md lines: the mean weight of each prior near a differing gate and elsewhere, and the figure."""
    if found is None:
        return []
    seed, rows, near = found
    priors, w = list(cfg.cases[case]), np.array([r["w"] for r in rows])
    lines = [f"Task weights along `{WEIGHTS_METHOD}`'s deterministic path (seed {seed}, first evaluation "
             f"episode), per step the weights in force (from the discriminator on the previous skill), near a "
             f"gate that differs between the prior mazes and elsewhere.", "",
             "| steps | n | " + " | ".join(f"w {p}" for p in priors) + " |", "|---|---|" + "---|" * len(priors)]
    for label, mask in (("near a differing gate", near), ("elsewhere", ~near)):
        cells = [f"{w[mask, i].mean():.2f}" if mask.any() else "-" for i in range(len(priors))]
        lines.append(f"| {label} | {int(mask.sum())} | " + " | ".join(cells) + " |")
    return lines + ["", f"![{case} task weights along a trajectory](weights_{case}.png)", ""]
