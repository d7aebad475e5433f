"""Stage 03: the task discriminator D(s_t, a_t, s_t+1) -> logits over a case's prior tasks.

For every case, a classifier over its m prior tasks, trained by cross-entropy on their demo
transitions (never the target's; class-balanced batches), split into train / held-out by episode
(per task, the same split as stage 02). During RL, `learners.weights` turns its output into the task
weights of MPR-RL (adaptive = softmax, hardmax = one-hot of the argmax, uniform = 1/m).

Two discriminators per case, each over the same prior tasks:
  <case>           trained on the experts' demos (the paper's); the experts act differently per task
                   (the circle's never turns), so it can read behaviour as well as dynamics;
  <case>_dynamics  trained on the shared probe policy's episodes (stage 01's probe_<task>.npz: one
                   policy, the same reset seeds in every task's env), so its transitions differ only
                   through the contact dynamics (docs/method.md, "Choices the paper leaves open").
The tasks differ only in part of the state space (peg: in contact; maze: where s' differs between them),
so the held-out accuracy is reported overall, per class, on the two sides of the domain's split
(domain.split: peg in contact or in free space; maze s' differs or alike), and per skill (the argmax of the
softmax averaged over H consecutive transitions, the rule `learners.weights` uses during RL).
A domain with dynamics_classes (maze) also gets dynamics_accuracy: a prediction counts as right when
the predicted task gives the true task's s' from the transition's (s, a): no (s, a, s') tells those apart.
Outputs in artifacts_dir/discriminator/, for <model> = <case> and <case>_dynamics:
  <model>/discriminator.pt, <model>/confusion.csv, <model>/confusion.png, <model>/metrics.csv,
  and metrics.csv (all models, written last). Each model's .pt and csv files have their digests <file>.sha256
  beside them: a model whose files do not match is not up to date, and is retrained.

  python 03_train_discriminator.py [--profile smoke] [--case hexagon] [--force] [key=value ...]
"""

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import config

if __name__ == "__main__":
    config.check_cli()  # a bad setting exits 2 here, in about a second, before torch and the simulators load

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from tqdm import tqdm

from mprrl import domains, loading
from mprrl.infra import artifacts, layout
from mprrl.learners import demo_data, nets
from mprrl.learners.demo_data import demo_path, episode_rows, split_episodes

MADE_BY = "03_train_discriminator.py (make discriminator)"


MADE_FROM = ("discriminator", "skills", "cases")  # the settings a discriminator depends on


def parse_args(argv=None):
    parser = config.make_parser(__doc__)
    parser.add_argument("--case", default="all", help="train only this case's discriminator, or 'all'")
    parser.add_argument("--force", action="store_true",
                        help="retrain discriminators whose inputs and settings are unchanged")
    return config.from_cli(parser, argv)


def models_of(cfg):
    """{model name: (case, the demo file prefix it trains on)}: a case reads its prior tasks only."""
    return {name: (case, prefix) for case in cfg.cases
            for name, prefix in ((case, ""), (f"{case}_dynamics", "probe_"))}


def fingerprint(cfg, domain, name, files):
    """Hash of everything a discriminator depends on: settings, seed, code, its data files' bytes."""
    code = [__file__, nets.__file__, demo_data.__file__, domain.__file__]  # a code change (or split's) retrains
    return artifacts.fingerprint([name, cfg.seed, cfg.discriminator.to_dict(), cfg.skills.horizon], code + files)


# ---- the data: transitions of each prior task, split by episode; held-out also as skill chunks ----
def load_transitions(cfg, tasks, prefix):
    """(train, held, held_chunks): per class, (obs, act, next_obs) tensors; chunks: [C, H] row ids into held's
    class, the consecutive non-overlapping H-step chunks of each held-out episode (the skill length over which RL
    averages D's softmax)."""
    dc, horizon, all_tasks = cfg.discriminator, cfg.skills.horizon, domains.tasks(cfg)
    train, held, held_chunks = [], [], []
    for task in tasks:
        demo = loading.demos(cfg, prefix + task)
        try:
            train_eps, held_eps = split_episodes(demo, dc.held_out_fraction, cfg.seed, task, all_tasks)
        except ValueError as e:  # too few demos to hold one out
            artifacts.fail(str(e))
        for part, eps in ((train, train_eps), (held, held_eps)):
            rows = np.concatenate([episode_rows(demo, e) for e in eps])
            part.append(tuple(torch.as_tensor(demo[k][rows]) for k in ("obs", "actions", "next_obs")))
        chunks, offset = [], 0
        for e in held_eps:
            n = len(episode_rows(demo, e))
            chunks += [offset + np.arange(t, t + horizon) for t in range(0, n - horizon + 1, horizon)]
            offset += n
        held_chunks.append(np.array(chunks, dtype=np.int64).reshape(-1, horizon))
    return train, held, held_chunks


# ---- train: cross-entropy with class-balanced batches (each task an equal share) ----
def train_discriminator(cfg, domain, name, train, held, rng):
    """(the frozen discriminator, train CE every step, class-mean held-out CE at ~40 steps)."""
    dc, m, obs_scale = cfg.discriminator, len(train), domain.obs_scale(cfg.env)
    # s' - s is tiny next to s: scale it by its own per-feature std on the training transitions
    delta = torch.cat([nobs - obs for obs, _, nobs in train])
    delta_scale = delta.std(0).clamp_min(1e-6)
    disc = nets.Discriminator(obs_scale.shape[0], train[0][1].shape[1], m, dc.hidden,
                              in_scale=obs_scale, delta_scale=delta_scale)
    opt = torch.optim.Adam(disc.parameters(), lr=dc.lr)
    per_class = max(1, dc.batch_size // m)
    labels = torch.arange(m).repeat_interleave(per_class)
    held_labels = [torch.full((len(h[0]),), i) for i, h in enumerate(held)]
    held_ce = lambda: np.mean([F.cross_entropy(disc(*h), y).item() for h, y in zip(held, held_labels)])
    checkpoints = set(np.linspace(0, dc.steps - 1, 41).astype(int).tolist())
    curve, held_curve = [], []
    bar = tqdm(range(dc.steps), desc=f"{name} discriminator", mininterval=1.0)
    for step in bar:
        picks = [torch.as_tensor(rng.integers(0, len(t[0]), per_class)) for t in train]
        obs, act, nobs = (torch.cat([t[k][i] for t, i in zip(train, picks)]) for k in range(3))
        loss = F.cross_entropy(disc(obs, act, nobs), labels)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        curve.append(loss.item())
        if step in checkpoints:
            with torch.no_grad():
                held_curve.append((step, held_ce()))
        bar.set_postfix(ce=f"{loss.item():.3f}", refresh=False)
    return nets.frozen(disc), curve, held_curve


# ---- held-out evaluation: per class, the domain's split (peg: contact / free), per skill, confusion ----
def evaluate(cfg, domain, name, case, tasks, disc, held, held_chunks):
    """(rows of metrics.csv, the confusion matrix [true, predicted]) on the held-out transitions, and the names
    of the domain's split's two sides."""
    m, rows = len(tasks), []
    add = lambda metric, value, data="": rows.append(dict(model=name, case=case, metric=metric, data=data,
                                                         value=float(value)))
    confusion = np.zeros((m, m), dtype=np.int64)
    correct, in_split, skill_correct = [], [], []  # in_split: the domain's (peg: in contact)
    dynamics_correct = []  # domains with dynamics_classes (maze): predictions of an indistinguishable task count
    with torch.no_grad():
        for label, ((obs, act, nobs), chunks) in enumerate(zip(held, held_chunks)):
            probs = torch.softmax(disc(obs, act, nobs), dim=-1)
            pred = probs.argmax(-1).numpy()
            np.add.at(confusion, (label, pred), 1)
            correct.append(pred == label)
            split, (name_in, name_out) = domain.split(cfg, tasks, obs, act, nobs)
            in_split.append(np.asarray(split))
            task = tasks[label]
            add("accuracy", (pred == label).mean(), task)
            inside = in_split[-1]
            add(f"accuracy_{name_in}", (pred == label)[inside].mean() if inside.any() else np.nan, task)
            add(f"accuracy_{name_out}", (pred == label)[~inside].mean() if (~inside).any() else np.nan, task)
            if hasattr(domain, "dynamics_classes"):  # right up to tasks no transition can tell apart there
                classes = domain.dynamics_classes(cfg, tasks, obs, act, nobs)
                same = classes[np.arange(len(pred)), pred] == classes[:, label]
                dynamics_correct.append(same)
                add(f"dynamics_accuracy_{name_in}", same[inside].mean() if inside.any() else np.nan, task)
            skill_pred = probs.numpy()[chunks].mean(1).argmax(-1) if len(chunks) else np.zeros(0, int)
            skill_correct.append(skill_pred == label)
            add("skill_accuracy", (skill_pred == label).mean() if len(chunks) else np.nan, task)
    correct, in_split = np.concatenate(correct), np.concatenate(in_split)
    add("accuracy", correct.mean(), "all")
    per_class = np.split(correct, np.cumsum(confusion.sum(1))[:-1])
    add("balanced_accuracy", np.mean([c.mean() for c in per_class]), "all")
    add("accuracy", correct[in_split].mean() if in_split.any() else np.nan, name_in)
    add("accuracy", correct[~in_split].mean() if (~in_split).any() else np.nan, name_out)
    add("skill_accuracy", np.concatenate(skill_correct).mean(), "all")
    if dynamics_correct:
        same = np.concatenate(dynamics_correct)
        add("dynamics_accuracy", same[in_split].mean() if in_split.any() else np.nan, name_in)
        add("dynamics_accuracy", same[~in_split].mean() if (~in_split).any() else np.nan, name_out)
    add("chance", 1.0 / m, "all")
    add(f"{name_in}_fraction", in_split.mean(), "all")
    add("held_out_transitions", len(correct), "all")
    return rows, confusion


def save_confusion_figure(name, tasks, confusion, curve, held_curve, path):
    """The held-out confusion matrix beside the cross-entropy curves."""
    m = len(tasks)
    fig, (ax_c, ax_l) = plt.subplots(1, 2, figsize=(9, 3.6))
    normalized = confusion / confusion.sum(1, keepdims=True).clip(min=1)
    ax_c.imshow(normalized, vmin=0, vmax=1, cmap="Blues")
    for i in range(m):
        for j in range(m):
            ax_c.text(j, i, f"{normalized[i, j]:.2f}\n({confusion[i, j]})", ha="center", va="center", fontsize=8,
                      color="white" if normalized[i, j] > 0.6 else "black")
    ax_c.set_xticks(range(m), tasks)
    ax_c.set_yticks(range(m), tasks)
    ax_c.set_xlabel("predicted")
    ax_c.set_ylabel("true")
    ax_c.set_title(f"{name}: held-out transitions")
    ax_l.plot(curve, lw=0.4, alpha=0.5, label="train")
    ax_l.plot(*zip(*held_curve), lw=1.6, color="C0", label="held-out (class mean)")
    ax_l.axhline(np.log(m), ls="--", c="gray", lw=0.8, label="chance (log m)")
    ax_l.set_xlabel("gradient step")
    ax_l.set_title("cross-entropy")
    ax_l.legend(fontsize=7)
    artifacts.save_figure(path, fig)
    plt.close(fig)


def train_model(cfg, domain, name, case, prefix, case_dir, stamp):
    """Train, measure and save one discriminator; its fingerprint is written last (the completion marker)."""
    tasks = list(cfg.cases[case])
    seed = artifacts.derive_seed(cfg.seed, f"discriminator_{name}")
    artifacts.seed_everything(seed)
    rng = np.random.default_rng(seed)
    source = "probe" if prefix else "demo"
    print(f"[{name}] discriminator over {', '.join(tasks)} from {source} episodes; seed {seed}")
    train, held, held_chunks = load_transitions(cfg, tasks, prefix)
    disc, curve, held_curve = train_discriminator(cfg, domain, name, train, held, rng)
    artifacts.save_torch(case_dir / layout.DISCRIMINATOR, {"discriminator": nets.packed(disc),
                                                         "prior_shapes": tasks})
    rows, confusion = evaluate(cfg, domain, name, case, tasks, disc, held, held_chunks)
    rows += [dict(model=name, case=case, metric=metric, data="all", value=float(value)) for metric, value in
             (("train_transitions", sum(len(t[0]) for t in train)), ("final_train_ce", np.mean(curve[-100:])),
              ("held_out_ce", held_curve[-1][1]))]
    confusion_df = pd.DataFrame(confusion, index=pd.Index(tasks, name="true"), columns=tasks)
    artifacts.save_csv(case_dir / "confusion.csv", confusion_df.reset_index(), checked=True)
    save_confusion_figure(name, tasks, confusion, curve, held_curve, case_dir / "confusion.png")
    artifacts.save_csv(case_dir / "metrics.csv", pd.DataFrame(rows), checked=True)
    artifacts.save_config(cfg, case_dir, announce=False, sections=MADE_FROM)
    artifacts.mark_complete(case_dir, stamp)  # last: marks the case complete


def write_metrics_table(cfg, out_dir, models):
    """discriminator/metrics.csv, the stage's make target: every model's metrics, last and only when all exist."""
    missing = [n for n in models if not artifacts.is_intact(out_dir / n / "metrics.csv")]
    tables = [artifacts.read_csv(out_dir / n / "metrics.csv", MADE_BY, keep_default_na=False,
                                 na_values={"value": [""]}) for n in models if n not in missing]
    for t in tables:
        name, case = t["model"].iloc[0], t["case"].iloc[0]
        print(f"\n== {name}: held-out accuracy (chance {1 / len(cfg.cases[case]):.3f}) ==")
        wide = t.pivot(index="metric", columns="data", values="value")
        print(wide[[c for c in wide.columns if c not in cfg.cases[case]] + list(cfg.cases[case])].to_string(
            float_format="%.3f", na_rep=""))
        print(artifacts.read_csv(out_dir / name / "confusion.csv", MADE_BY).to_string(index=False))
    if missing:
        print(f"\nnot writing discriminator/metrics.csv: models not trained yet: {', '.join(missing)} "
              f"(run without --case to train them)")
    else:
        artifacts.save_csv(out_dir / "metrics.csv", pd.concat(tables, ignore_index=True))
        print(f"\nwrote {out_dir / 'metrics.csv'}")


def main(cfg, args):
    domain, models = domains.get(cfg.domain), models_of(cfg)
    torch.set_num_threads(cfg.torch_threads)
    if args.case != "all" and args.case not in cfg.cases:
        artifacts.fail(f"--case {args.case}: not a case of params.yaml (cases: {', '.join(cfg.cases)})")
    selected = [name for name, (case, _) in models.items() if args.case in ("all", case)]
    for name in selected:  # check every input before any work
        case, prefix = models[name]
        for task in cfg.cases[case]:
            artifacts.require(demo_path(cfg, prefix + task), "01_collect_demos.py (make demos)")
    out_dir = artifacts.stage_dir(cfg, "discriminator")
    artifacts.save_config(cfg, out_dir, sections=MADE_FROM)
    for name in selected:
        case, prefix = models[name]
        case_dir = artifacts.stage_dir(cfg, "discriminator", name)
        stamp = fingerprint(cfg, domain, name, [demo_path(cfg, prefix + t) for t in cfg.cases[case]])
        if not args.force and artifacts.is_up_to_date(case_dir, stamp):
            print(f"[{name}] up to date (inputs and settings unchanged), skipping; --force retrains")
            continue
        train_model(cfg, domain, name, case, prefix, case_dir, stamp)
    write_metrics_table(cfg, out_dir, models)


if __name__ == "__main__":
    args, cfg = parse_args()
    main(cfg, args)
