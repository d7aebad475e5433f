"""Stage 03b: the gates, what a family and its priors must do before any RL run, measured and tabled.

A grid can only test the paper's claim if the family needs transfer and the priors carry their demos.
So before stage 04, for every case (target, prior tasks), measured on gates.episodes fixed reset seeds
shared by every source (artifacts.eval_reset_seeds: the evaluation episodes and more):
  expert         the scripted expert's success on each task (stage 01: kept demos over attempts)
                 >= gates.expert_min
  own prior      each task's own prior alone on its own task (the high-level policy fixed at the prior's
                 mean skill, decoded open loop): a prior task's from the case's skill model, the target's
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
                 (domain.gates_figures(cfg, results_dir) -> markdown lines), if it has any
A gate that fails is reported, not enforced: it changes the family or the skill stage, never a method.
Writes into results_dir: gates.csv (gate, case, source, task, value, threshold, holds) and gates.md
(the table, last: the Makefile's target), with config.yaml beside them.

  python 03b_check_gates.py [--profile smoke] [key=value ...]
"""
import json
from pathlib import Path

import pandas as pd
import torch

import domains
from infra import artifacts, config
from learners import nets, rollout

COLUMNS = ["gate", "case", "source", "task", "value", "threshold", "holds"]


# ---- inputs: every file a gate reads, checked before any work ----
def inputs(cfg, case):
    art = Path(cfg.artifacts_dir)
    tasks = [case, *cfg.cases[case]]
    return ([art / "demos" / f"{t}.json" for t in tasks]
            + [art / "skills" / case / "skill_model.pt", art / "skills" / f"oracle_{case}" / "skill_model.pt"]
            + [art / "discriminator" / name / "metrics.csv" for name in (case, f"{case}_dynamics")])


def gate_row(gate, case, source, task, value, threshold, at_least=True):
    """One measured gate: it holds when value >= threshold (at_least) or <= threshold."""
    holds = value >= threshold if at_least else value <= threshold
    return dict(gate=gate, case=case, source=source, task=task, value=float(value),
                threshold=("≥ " if at_least else "≤ ") + f"{threshold:.2f}", holds=bool(holds))


# ---- the gates ----
def expert_gates(cfg, case):
    rows = []
    for task in [case, *cfg.cases[case]]:
        stats = json.loads((Path(cfg.artifacts_dir) / "demos" / f"{task}.json").read_text())
        rows.append(gate_row("expert", case, "scripted expert", task, stats["success_rate"], cfg.gates.expert_min))
    return rows


def prior_gates(cfg, case, domain, models, seeds):
    """Own priors on their own tasks, then every non-target prior and the pooled one on the target."""
    g, rows, own = cfg.gates, [], {}
    for task in [*cfg.cases[case], case]:
        model = models["oracle"] if task == case else models["case"]
        env = domain.make_env(task, cfg.env)
        own[task] = rollout.success_rate(env, rollout.prior_actor(model, task), seeds)
        env.close()
        source = f"{task} (oracle)" if task == case else task
        rows.append(gate_row("own prior", case, source, task, own[task], g.own_prior_min))
    env = domain.make_env(case, cfg.env)
    for source in [*cfg.cases[case], "pooled"]:
        value = rollout.success_rate(env, rollout.prior_actor(models["case"], source), seeds)
        if g.non_target_max is not None:
            rows.append(gate_row("non-target prior", case, source, case, value, g.non_target_max, at_least=False))
        if g.non_target_max_ratio is not None:
            ratio = value / own[case] if own[case] > 0 else (0.0 if value == 0 else float("inf"))
            rows.append(gate_row("non-target / own", case, f"{source} ({value:.2f} / {own[case]:.2f})", case,
                                 ratio, g.non_target_max_ratio, at_least=False))
    env.close()
    return rows


def discriminator_gates(cfg, case, domain):
    rows = []
    for name in (case, f"{case}_dynamics"):
        metrics = pd.read_csv(Path(cfg.artifacts_dir) / "discriminator" / name / "metrics.csv")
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
    for case in cfg.cases:
        for path in inputs(cfg, case):
            artifacts.require(path)
    domain, seeds = domains.get(cfg.domain), artifacts.eval_reset_seeds(cfg.seed, cfg.gates.episodes)
    rows = []
    for case in cfg.cases:
        skills = Path(cfg.artifacts_dir) / "skills"
        models = {"case": nets.load_skill_model(skills / case / "skill_model.pt"),
                  "oracle": nets.load_skill_model(skills / f"oracle_{case}" / "skill_model.pt")}
        rows += expert_gates(cfg, case) + prior_gates(cfg, case, domain, models, seeds)
        rows += discriminator_gates(cfg, case, domain)
        if hasattr(domain, "gates"):
            rows += domain.gates(cfg, case, models["case"], seeds)
        print(pd.DataFrame([r for r in rows if r["case"] == case], columns=COLUMNS).to_string(index=False))
    table = pd.DataFrame(rows, columns=COLUMNS)
    results_dir = Path(cfg.results_dir)
    artifacts.save_csv(results_dir / "gates.csv", table)
    artifacts.save_config(cfg, results_dir)
    markdown = gates_markdown(cfg, table)
    if hasattr(domain, "gates_figures"):  # e.g. the maze's layouts with the region switch's trajectories
        markdown += "\n" + "\n".join(domain.gates_figures(cfg, results_dir)) + "\n"
    artifacts.write_text(results_dir / "gates.md", markdown)  # last: the Makefile's target
    print("\n" + markdown)


if __name__ == "__main__":
    main()
