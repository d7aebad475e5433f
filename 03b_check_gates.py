"""Stage 03b: the gates, what a family and its priors must do before any RL run, measured and tabled.

A grid can only test the paper's claim if the family needs transfer and the priors carry their demos.
So before stage 04, for every case (target, prior tasks), measured on gates.episodes fixed reset seeds
shared by every source (artifacts.eval_reset_seeds: the evaluation episodes and more):
  expert         the scripted expert's success on each task (stage 01: kept demos over attempts)
                 >= gates.expert_min
  own prior      each task's own prior alone on its own task (the high-level policy fixed at the prior's
                 mean skill, through the skill decoder): a prior task's from the case's skill model, the target's
                 from its oracle skill model; >= gates.own_prior_min
  non-target     each prior task's prior and the pooled prior alone on the target: at most
                 gates.non_target_max (absolute, if set) and gates.non_target_max_ratio x the own prior
                 (if set): where one of them does as well as the target's own, the case tests no transfer
  discriminator  held-out accuracy of both discriminators (stage 03) on the in-side of the domain's split
                 (peg: in contact; maze: where s' differs between the prior mazes) >= gates.discriminator_min;
                 with the domain's dynamics_classes (maze) its dynamics_accuracy, right up to tasks alike there
                 (the exact accuracy beside it)
  the domain's   domain.gates(cfg, case, skill_model, reset_seeds) rows, if it has any (the maze: the
  own            region switch of the learned priors, and the scripted experts' checks), and its figures
                 (figures.gates_figures(cfg, results_dir) -> markdown lines), if it has any
A gate that fails is reported, not enforced: it changes the family or the skill stage, never a method.

The family card: for every target of `cases` and `card_cases`, each prior source alone on the target, on
the same seeds: each other task's prior, the pooled and the uniform product prior (the target's case model),
and the target's own prior (its oracle). A target tests transfer when no single other task's prior reaches
gates.non_target_max_ratio x the own (and, if set, stays at most gates.non_target_max).

Writes into results_dir (<artifacts_dir>/results for a scratch artifacts_dir, mprrl/infra/config.py): gates.csv
(gate, case, source, task, value, threshold, holds), family_card.csv (target, source, success),
family_card.png (the heatmap) and gates.md (both tables, last: the Makefile's target), with config.yaml
beside them.

  python 03b_check_gates.py [--profile smoke] [key=value ...]
"""
from pathlib import Path

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import config

if __name__ == "__main__":
    config.check_cli()  # a bad setting exits 2 here, in about a second, before torch and the simulators load

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
import torch

from mprrl import domains, loading
from mprrl.infra import artifacts, layout
from mprrl.learners import rollout

COLUMNS = ["gate", "case", "source", "task", "value", "threshold", "holds"]


# ---- inputs: every file a gate reads, checked before any work ----
def card_targets(cfg):
    """{target: its prior tasks} of the family card: the grid's cases, then card_cases (no RL grid)."""
    return config.model_cases(cfg)


def skill_models(cfg, target):
    """The target's case model (its prior tasks' priors, pooled) and its oracle (its own prior)."""
    skills = Path(cfg.artifacts_dir) / "skills"
    return [skills / target / layout.SKILL_MODEL, skills / f"oracle_{target}" / layout.SKILL_MODEL]


def inputs(cfg):
    art, files = Path(cfg.artifacts_dir), []
    for case in cfg.cases:
        files += [art / "demos" / f"{t}.json" for t in [case, *cfg.cases[case]]]
        files += [art / "discriminator" / name / "metrics.csv" for name in (case, f"{case}_dynamics")]
    return files + [path for target in card_targets(cfg) for path in skill_models(cfg, target)]


def gate_row(gate, case, source, task, value, threshold, at_least=True):
    """One measured gate: it holds when value >= threshold (at_least) or <= threshold."""
    holds = value >= threshold if at_least else value <= threshold
    return dict(gate=gate, case=case, source=source, task=task, value=float(value),
                threshold=("≥ " if at_least else "≤ ") + f"{threshold:.2f}", holds=bool(holds))


# ---- the gates ----
def expert_gates(cfg, case):
    rows = []
    for task in [case, *cfg.cases[case]]:
        stats = artifacts.read_json(Path(cfg.artifacts_dir) / "demos" / f"{task}.json")
        rows.append(gate_row("expert", case, "scripted expert", task, stats["success_rate"], cfg.gates.expert_min))
    return rows


def prior_gates(cfg, case, domain, models, seeds, card):
    """Own priors on their own tasks, then every non-target prior and the pooled one on the target (the
    target's rows read from the family card, measured on the same seeds)."""
    g, rows, own = cfg.gates, [], {}
    on_target = card[card.target == case].set_index("source")["success"]
    for task in [*cfg.cases[case], case]:
        if task == case:
            own[task] = on_target["own"]
        else:
            env = domain.make_env(task, cfg.env)
            own[task] = rollout.success_rate(env, rollout.prior_actor(models["case"], task), seeds)
            env.close()
        source = f"{task} (oracle)" if task == case else task
        rows.append(gate_row("own prior", case, source, task, own[task], g.own_prior_min))
    for source in [*cfg.cases[case], "pooled"]:
        value = on_target[source]
        if g.non_target_max is not None:
            rows.append(gate_row("non-target prior", case, source, case, value, g.non_target_max, at_least=False))
        if g.non_target_max_ratio is not None:
            ratio = value / own[case] if own[case] > 0 else (0.0 if value == 0 else float("inf"))
            rows.append(gate_row("non-target / own", case, f"{source} ({value:.2f} / {own[case]:.2f})", case,
                                 ratio, g.non_target_max_ratio, at_least=False))
    return rows


# ---- the family card: every prior source alone on every target, the same seeds for each ----
def family_card(cfg, domain, seeds):
    """DataFrame (target, source, success): each other task's prior, the pooled and the uniform product
    prior (from the target's case model) and the target's own prior (its oracle) alone on the target."""
    rows = []
    for target, prior_tasks in card_targets(cfg).items():
        case_model, oracle = (loading.skill_model(path) for path in skill_models(cfg, target))
        actors = {task: rollout.prior_actor(case_model, task) for task in prior_tasks}
        actors["pooled"] = rollout.prior_actor(case_model, "pooled")
        actors["product"] = rollout.product_actor(case_model, prior_tasks)
        actors["own"] = rollout.prior_actor(oracle, target)
        env = domain.make_env(target, cfg.env)
        for source, act in actors.items():
            rows.append(dict(target=target, source=source, success=rollout.success_rate(env, act, seeds)))
            print(f"family card: {source:>8} prior alone on {target}: {rows[-1]['success']:.2f}")
        env.close()
    return pd.DataFrame(rows, columns=["target", "source", "success"])


def transfer_verdicts(cfg, card):
    """{target: (best single other task, its success, own success, tests transfer)}: a target tests transfer
    when no single other task's prior reaches gates.non_target_max_ratio x the own (or non_target_max)."""
    g, verdicts = cfg.gates, {}
    for target in dict.fromkeys(card.target):
        prior_tasks, value = card_targets(cfg)[target], card[card.target == target].set_index("source")["success"]
        best = max(prior_tasks, key=lambda task: value[task])
        tests = ((g.non_target_max_ratio is None or value[best] < g.non_target_max_ratio * value["own"])
                 and (g.non_target_max is None or value[best] <= g.non_target_max))
        verdicts[target] = (best, value[best], value["own"], bool(tests))
    return verdicts


def card_grid(cfg, card):
    """The card as a targets x sources table: a column per task (the target's own prior on the diagonal),
    then pooled and product."""
    tasks = [t for t in domains.tasks(cfg) if t in {s for s in card.source} | set(card.target)]
    grid = card.assign(source=[t if s == "own" else s for t, s in zip(card.target, card.source)])
    grid = grid.pivot(index="target", columns="source", values="success")
    return grid.reindex(index=[t for t in tasks if t in grid.index], columns=tasks + ["pooled", "product"])


def card_figure(cfg, card, path):
    grid = card_grid(cfg, card)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * grid.shape[1], 0.9 + 0.6 * grid.shape[0]))
    ax.imshow(grid.to_numpy(dtype=float), vmin=0, vmax=1, cmap="viridis")
    for (i, j), value in pd.DataFrame(grid.to_numpy()).stack().items():
        own = grid.index[i] == grid.columns[j]
        ax.text(j, i, f"{value:.2f}", ha="center", va="center", fontsize=9, fontweight="bold" if own else None,
                color="black" if value > 0.6 else "white")
        if own:
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2, color="red"))
    ax.set_xticks(range(grid.shape[1]), grid.columns)
    ax.set_yticks(range(grid.shape[0]), grid.index)
    ax.set_xlabel("prior source (red: the target's own prior, its oracle)")
    ax.set_ylabel("target")
    ax.set_title(f"{cfg.domain}: each prior alone on the target ({cfg.gates.episodes} fixed episodes)", fontsize=9)
    artifacts.save_figure(path, fig)
    plt.close(fig)


def discriminator_gates(cfg, case, domain):
    rows = []
    for name in (case, f"{case}_dynamics"):
        metrics = artifacts.read_csv(Path(cfg.artifacts_dir) / "discriminator" / name / "metrics.csv")
        accuracy = metrics[metrics.metric == "accuracy"].set_index("data")["value"]
        side = next(d for d in accuracy.index if d not in ("all", *cfg.cases[case]))  # the split's in-side
        dynamics = metrics[metrics.metric == "dynamics_accuracy"].set_index("data")["value"]
        if side in dynamics.index:  # the domain's tasks are alike in places: the gate is up to them
            source, value = f"{name} (exact {accuracy[side]:.2f})", dynamics[side]
        else:
            source, value = name, accuracy[side]
        rows.append(gate_row(f"discriminator ({side})", case, source, case, value, cfg.gates.discriminator_min))
    return rows


def escape_bars(text):
    """A markdown table cell: "|" would end it."""
    return text.replace("|", "\\|")


def card_markdown(cfg, card):
    grid, verdicts = card_grid(cfg, card), transfer_verdicts(cfg, card)
    decoding = "open loop" if cfg.skills.decoder == "open_loop" else "decoded closed loop"
    lines = ["## The family card", "", f"Each prior alone on the target (mean skill, {decoding}), success over "
             f"{cfg.gates.episodes} fixed episodes shared by every source; bold: the target's own prior (its "
             "oracle). Figure: `family_card.png`.", "",
             "| target | " + " | ".join(grid.columns) + " | best other / own | tests transfer |",
             "|---|" + "---|" * (len(grid.columns) + 2)]
    for target, row in grid.iterrows():
        best, value, own, tests = verdicts[target]
        cells = [f"**{v:.2f}**" if c == target else f"{v:.2f}" for c, v in row.items()]
        ratio = f"{value / own:.2f}" if own > 0 else "-"
        lines.append(f"| {target} | " + " | ".join(cells) + f" | {best}: {value:.2f} / {own:.2f} = {ratio} | "
                     f"{'yes' if tests else '**no**'} |")
    return lines + [""]


def gates_markdown(cfg, table):
    lines = [f"# Gates (domain `{cfg.domain}`, profile `{cfg.profile}`, {cfg.gates.episodes} fixed episodes per "
             f"prior source)", "", "Measured before any RL run (03b_check_gates.py). A failing gate changes the "
             "family or the skill stage, never a method.", ""]
    for case in cfg.cases:
        rows = table[table.case == case]
        lines += [f"### case `{case}` (priors: {', '.join(cfg.cases[case])})", "",
                  "| gate | source | on task | value | threshold | holds |", "|---|---|---|---|---|---|"]
        lines += [f"| {r.gate} | {escape_bars(r.source)} | {r.task} | {r.value:.2f} | {r.threshold} | "
                  f"{'yes' if r.holds else '**no**'} |" for r in rows.itertuples()]
        lines.append("")
    failed = table[~table.holds]
    lines.append(f"{len(table) - len(failed)} of {len(table)} gates hold" + (
        ": every gate holds." if failed.empty else "; failing: " + ", ".join(
            f"{r.gate} {r.source} on {r.task} ({r.case})" for r in failed.itertuples()) + "."))
    return "\n".join(lines) + "\n"


def main():
    args, cfg = config.from_cli(config.make_parser(__doc__))
    torch.set_num_threads(cfg.torch_threads)
    for path in inputs(cfg):
        artifacts.require(path)
    domain, seeds = domains.get(cfg.domain), artifacts.eval_reset_seeds(cfg.seed, cfg.gates.episodes)
    card = family_card(cfg, domain, seeds)
    rows = []
    for case in cfg.cases:
        models = {"case": loading.skill_model(skill_models(cfg, case)[0])}
        rows += expert_gates(cfg, case) + prior_gates(cfg, case, domain, models, seeds, card)
        rows += discriminator_gates(cfg, case, domain)
        if hasattr(domain, "gates"):
            rows += domain.gates(cfg, case, models["case"], seeds)
        print(pd.DataFrame([r for r in rows if r["case"] == case], columns=COLUMNS).to_string(index=False))
    table = pd.DataFrame(rows, columns=COLUMNS)
    results_dir = Path(cfg.results_dir)
    artifacts.save_csv(results_dir / "gates.csv", table)
    artifacts.save_csv(results_dir / "family_card.csv", card)
    card_figure(cfg, card, results_dir / "family_card.png")
    artifacts.save_config(cfg, results_dir)
    markdown = gates_markdown(cfg, table) + "\n" + "\n".join(card_markdown(cfg, card)) + "\n"
    figures = domains.figures(cfg.domain)
    if hasattr(figures, "gates_figures"):  # e.g. the maze's layouts with the region switch's trajectories
        markdown += "\n" + "\n".join(figures.gates_figures(cfg, results_dir)) + "\n"
    artifacts.write_text(results_dir / "gates.md", markdown)
    print("\n" + markdown)


if __name__ == "__main__":
    main()
