"""The evidence tables: each prior alone on the target, and the discriminators on the target's demos."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mprrl.infra import artifacts, layout
from mprrl.learners import demo_data, nets, rollout


def table_per_case(cfg, make_rows, csv_path, what):
    """{case: rows} of make_rows(case) for every case that has its inputs, saved as one CSV with a case
    column; a case whose make_rows returns a string (what is missing) is skipped with a warning.
    Rows may be grouped ({group: rows}, e.g. per discriminator); the CSV then has a `group` column."""
    tables = {case: make_rows(case) for case in cfg.cases}
    for case, found in tables.items():
        if isinstance(found, str):
            kept = kept_rows(csv_path, case)  # an earlier stage 05's rows, made when the inputs were there
            print(f"WARNING: {what.format(case=case)} " + (f"not remade: {found}; its rows in {csv_path} are kept"
                                                           if kept else f"skipped: {found}"), file=sys.stderr)
            tables[case] = regroup(kept) if kept else found
    tables = {case: found for case, found in tables.items() if not isinstance(found, str)}
    flat = [dict(case=c, **({} if g is None else {"group": g}), **row) for c, found in tables.items()
            for g, rows in (found.items() if isinstance(found, dict) else [(None, found)]) for row in rows]
    if flat:
        artifacts.save_csv(csv_path, pd.DataFrame(flat))
    return tables


def kept_rows(csv_path, case):
    """The rows of `case` in the table an earlier stage 05 wrote at csv_path (for an output whose inputs, models
    or checkpoints, are absent now: stage 05 on the run store alone), or [] if there are none."""
    if not Path(csv_path).exists():
        return []
    table = pd.read_csv(csv_path)
    return table[table.case == case].to_dict("records") if "case" in table else []


def regroup(rows):
    """table_per_case's {group: rows} (or rows) of a case's rows as saved in its CSV (case, group, ...)."""
    strip = lambda r: {k: v for k, v in r.items() if k not in ("case", "group")}
    if "group" not in rows[0]:
        return [strip(r) for r in rows]
    return {g: [strip(r) for r in rows if r["group"] == g] for g in dict.fromkeys(r["group"] for r in rows)}


def prior_rollouts(cfg, domain, case):
    """Each prior task's prior, the pooled prior and the target's own (oracle) prior rolled out on the
    target: rows (prior, episodes, success_rate, mean_return), or what is missing."""
    skills = Path(cfg.artifacts_dir) / "skills"
    paths = {"case": skills / case / layout.SKILL_MODEL, "oracle": skills / f"oracle_{case}" / layout.SKILL_MODEL}
    for path in paths.values():
        if not path.exists():
            return f"no {path} (made by {artifacts.MADE_BY['skills']})"
    models = {k: loading.skill_model(p) for k, p in paths.items()}
    sources = [(name, models["case"]) for name in [*cfg.cases[case], "pooled"]] + [(case, models["oracle"])]
    env, rows = domain.make_env(case, cfg.env), []
    seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.plots.prior_rollout_episodes)  # the eval seeds and more
    for name, model in sources:
        act = rollout.prior_actor(model, name)
        results = [rollout.episode(env, act, seed) for seed in seeds]  # the high-level policy at the prior's mean
        label = f"{name} (oracle)" if name == case else name
        rows.append(dict(prior=label, episodes=len(seeds),
                         success_rate=float(np.mean([r["success"] for r in results])),
                         mean_return=float(np.mean([r["return"] for r in results]))))
    env.close()
    return rows


def discriminator_on_target(cfg, domain, case):
    """Both discriminators' softmax on the target task's expert transitions: {"demos" | "dynamics":
    rows for all transitions and each side of domain.split (transitions, n, softmax_<prior>,
    argmax_<prior>)}, or a string saying what is missing. Only reads the target's demos to evaluate D."""
    out = {}
    for kind, folder in (("demos", case), ("dynamics", f"{case}_dynamics")):
        disc_path = Path(cfg.artifacts_dir) / "discriminator" / folder / layout.DISCRIMINATOR
        demo_path = demo_data.demo_path(cfg, case)
        for path, stage in ((disc_path, "discriminator"), (demo_path, "demos")):
            if not path.exists():
                return f"no {path} (made by {artifacts.MADE_BY[stage]})"
        out[kind] = discriminator_rows(cfg, domain, case, *loading.discriminator(disc_path))
    return out


def discriminator_rows(cfg, domain, case, disc, priors):
    demo = loading.demos(cfg, case)
    obs, act, nobs = (torch.as_tensor(demo[k], dtype=torch.float32) for k in ("obs", "actions", "next_obs"))
    with torch.no_grad():
        probs = torch.softmax(disc(obs, act, nobs), dim=-1).numpy()
    inside, (name_in, name_out) = domain.split(cfg, priors, demo["obs"], demo["actions"], demo["next_obs"])
    inside = np.asarray(inside, dtype=bool)
    rows = []
    for name, mask in (("all", np.ones(len(probs), bool)), (name_in, inside), (name_out, ~inside)):
        if not mask.any():
            continue
        picked = np.bincount(probs[mask].argmax(1), minlength=len(priors)) / mask.sum()
        rows.append(dict(transitions=name, n=int(mask.sum()),
                         **{f"softmax_{p}": float(probs[mask, i].mean()) for i, p in enumerate(priors)},
                         **{f"argmax_{p}": float(picked[i]) for i, p in enumerate(priors)}))
    return rows
