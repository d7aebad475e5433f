"""Stage 02: skill models (SPiRL skill VAE + skill priors), oracle skill models and BC policies.

For every case (target task -> prior tasks, `cases` and the family card's `card_cases` in params.yaml):
  1. a skill VAE q(z | a_t..a_t+H-1), p(a_t..a_t+H-1 | z) on the prior tasks' demos only,
  2. one skill prior p_i(z | s_t) per prior task, on that task's demos, and a pooled prior on all
     of them (for `spirl`), all fitted to the frozen VAE's q(z | a) (detached),
  3. a behaviour-cloning policy (the env's flat actions, tanh Gaussian) on the pooled prior demos (bc_sac).
For every target task, the oracle skill model: a VAE and one prior on that task's own demos
(spirl_oracle). Nothing of a case but its oracle reads the target task's demos.

Demos are split into train / held-out by episode (per task, the same split as stage 03). Metrics
on held-out episodes: reconstruction MSE against the mean-action-sequence baseline, KL, and the
prior NLL matrix (prior of task i on held-out windows of task j). The priors' fit (mprrl/learners/skill_fit.py)
on their training and held-out windows alike: fit_nll_<split>, the NLL of the posterior mean skill, and for
each of the domain's optional FIT_CHANNELS {name: action index} fit_<c>_agree_<split>, the share of windows
whose channel summed over the H actions decoded from the prior's mean has the sign of the demo's (windows
with |demo sum| > skills.fit_min_channel_sum, counted in fit_<c>_windows_<split>), replay_<c>_agree_<split>
the same decoded from the posterior mean. Outputs in artifacts_dir/skills/:
  <case>/skill_model.pt, <case>/bc_policy.pt, oracle_<task>/skill_model.pt,
  <model>/losses.png, <model>/metrics.csv, <model>/fit_windows.csv (the fit of every window, with its
  episode and step), and metrics.csv (all models, written last). Each .pt and each model's csv has its digest
  <file>.sha256 beside it: a model whose files do not match is not up to date, and is retrained.

  python 02_train_vae_priors.py [--profile smoke] [--case hexagon] [--force] [key=value ...]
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
from tqdm import tqdm

from mprrl import domains, loading
from mprrl.infra import artifacts, layout
from mprrl.learners import demo_data, nets, rollout, skill_fit
from mprrl.learners.demo_data import (action_windows, demo_path, split_episodes, transitions,
                                window_ids, window_states)

MADE_BY = "02_train_vae_priors.py (make skills)"
MADE_FROM = ("skills", "env", "cases", "card_cases")  # the settings a model depends on, in its config.yaml
TENSORS = ("obs", "actions", "states", "t_obs", "t_act")  # what a task's windows and transitions hold


def parse_args(argv=None):
    parser = config.make_parser(__doc__)
    parser.add_argument("--case", default="all",
                        help="train only this case (its skill model, BC policy and its target's oracle), or 'all'")
    parser.add_argument("--force", action="store_true",
                        help="retrain models whose inputs and settings are unchanged")
    return config.from_cli(parser, argv)


def models_of(cfg):
    """{model name: the tasks whose demos it reads}: a case's model reads only its prior tasks, an oracle only its
    own task (the leak test checks it). The grid's cases and the family card's other targets."""
    models = {}
    for target, prior_tasks in config.model_cases(cfg).items():
        models[target] = list(prior_tasks)
        models[f"oracle_{target}"] = [target]
    return models


def fingerprint(cfg, domain, name, tasks):
    """Hash of everything a model depends on: settings, seed, code, and its demo files' bytes."""
    code = [__file__, nets.__file__, demo_data.__file__, skill_fit.__file__]  # a code change retrains too
    settings = [name, tasks, cfg.seed, cfg.skills.to_dict(), fit_channels(domain)]
    if cfg.skills.model_restarts > 1:  # the restarts are judged by rollouts: the env is an input too
        settings.append(cfg.env.to_dict())
        code += [rollout.__file__, *domain.CODE["env"]]
    return artifacts.fingerprint(settings, code + [demo_path(cfg, t) for t in tasks])


def fit_channels(domain):
    """{name: action index} whose sign agreement the fit metrics compare (the domain's FIT_CHANNELS, optional)."""
    return getattr(domain, "FIT_CHANNELS", {})


def eval_steps(steps):
    """The ~40 gradient steps at which the held-out loss is measured."""
    return set(np.linspace(0, steps - 1, 41).astype(int).tolist())


def batches(n, batch_size, steps, rng):
    """`steps` index batches drawn with replacement from range(n)."""
    for _ in range(steps):
        yield torch.as_tensor(rng.integers(0, n, batch_size))


def restart_seed(seed, name, r):
    """Restart 0 is the model's own seed, so model_restarts = 1 trains exactly the model of one training."""
    return artifacts.derive_seed(seed, name) if r == 0 else artifacts.derive_seed(seed, name, "restart", r)


# ---- the data: H-step windows (start obs, actions) and transitions, split by episode ----
def load_windows(cfg, tasks):
    """(train, held): task -> dict(obs [W, obs_dim], actions [W, H, act_dim], states [W, H, obs_dim], t_obs, t_act,
    ids (episode, step) of each window), split by episode as stage 03 splits them."""
    sk, all_tasks, train, held = cfg.skills, domains.tasks(cfg), {}, {}
    for task in tasks:
        demo = loading.demos(cfg, task)
        try:
            train_eps, held_eps = split_episodes(demo, sk.held_out_fraction, cfg.seed, task, all_tasks)
        except ValueError as e:  # too few demos to hold one out
            artifacts.fail(str(e))
        for part, eps in ((train, train_eps), (held, held_eps)):
            obs, acts = action_windows(demo, eps, sk.horizon)
            t_obs, t_act, _ = transitions(demo, eps)
            part[task] = {k: torch.as_tensor(v) for k, v in
                          dict(obs=obs, actions=acts, states=window_states(demo, eps, sk.horizon), t_obs=t_obs,
                               t_act=t_act).items()}
            part[task]["ids"] = window_ids(demo, eps, sk.horizon)
        if len(train[task]["actions"]) == 0 or len(held[task]["actions"]) == 0:
            artifacts.fail(f"{task}: no {sk.horizon}-step windows in the train or held-out demos")
    return train, held


def pooled(part, tasks, keys=TENSORS):
    return {k: torch.cat([part[t][k] for t in tasks]) for k in keys}


def window_data(part):
    """One task's windows as skill_fit.fit_tables reads them: obs, actions and their (episode, step)."""
    return dict(obs=part["obs"], actions=part["actions"], states=part["states"], episode=part["ids"][0],
                step=part["ids"][1])


def fit_windows(vae, priors, tasks, train, held, channels):
    """skill_fit.fit_tables of every prior on the windows it was fitted to (train) or held out from (held):
    a task's prior on its task's, the pooled prior on all of the model's tasks'."""
    reads = {p: (prior, tasks if p == "pooled" else [p]) for p, prior in priors.items()}
    parts = {split: {t: window_data(data[t]) for t in tasks} for split, data in (("train", train), ("held", held))}
    return skill_fit.fit_tables(vae, reads, parts, channels)


# ---- 1, 2, 3: the VAE, the priors, the BC policy ----
def train_vae(sk, obs_scale, name, pooled_train, pooled_held, rng, curves):
    """1. The skill VAE: reconstruction + beta * KL(q || N(0, I)) on all of the model's windows."""
    act_dim, obs_dim = pooled_train["actions"].shape[-1], pooled_train["obs"].shape[-1]
    closed_loop = dict(obs_dim=obs_dim, obs_scale=obs_scale) if sk.decoder == "closed_loop" else {}
    vae = nets.SkillVAE(sk.horizon, act_dim, sk.latent_dim, sk.vae_hidden, **closed_loop)
    opt = torch.optim.Adam(vae.parameters(), lr=sk.lr)
    curves["VAE rec MSE train"], curves["VAE rec MSE held"] = [], []
    checkpoints = eval_steps(sk.vae_steps)
    bar = tqdm(batches(len(pooled_train["actions"]), sk.batch_size, sk.vae_steps, rng), total=sk.vae_steps,
               desc=f"{name} VAE", mininterval=1.0)
    for step, idx in enumerate(bar):
        loss, rec, kl = nets.vae_loss(vae, pooled_train["actions"][idx], sk.beta, pooled_train["states"][idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        curves["VAE rec MSE train"].append((step, rec.item()))
        if step in checkpoints:
            with torch.no_grad():
                held_actions, held_states = pooled_held["actions"], pooled_held["states"]
                held_rec = ((vae.decode(vae.encode(held_actions, held_states)[0], held_states)
                             - held_actions) ** 2).mean().item()
            curves["VAE rec MSE held"].append((step, held_rec))
        bar.set_postfix(rec=f"{rec.item():.4f}", kl=f"{kl.item():.1f}", refresh=False)
    return nets.frozen(vae)


def encode_windows(vae, tasks, train, held):
    """q(z | a) of the frozen VAE on every window (the priors' targets), into each part's q_mean, q_log_std."""
    with torch.no_grad():
        for part in (train, held):
            for task in tasks:
                part[task]["q_mean"], part[task]["q_log_std"] = vae.encode(part[task]["actions"],
                                                                            part[task]["states"])


def train_priors(sk, obs_scale, name, vae, tasks, is_oracle, train, held, rng, curves):
    """2. The skill priors p_i(z|s): one per task (+ pooled for a case), on q(z|a) of the frozen VAE."""
    encode_windows(vae, tasks, train, held)
    prior_data = {task: train[task] for task in tasks}
    held_prior_data = {task: held[task] for task in tasks}
    if not is_oracle:
        keys = ("obs", "q_mean", "q_log_std")
        prior_data["pooled"], held_prior_data["pooled"] = pooled(train, tasks, keys), pooled(held, tasks, keys)
    obs_dim = train[tasks[0]]["obs"].shape[-1]
    priors = {p: nets.GaussianMLP(obs_dim, sk.latent_dim, sk.prior_hidden, in_scale=obs_scale,
                                  min_log_std=sk.prior_min_log_std) for p in prior_data}
    # One Adam over all priors: their losses touch disjoint parameters, so this equals one Adam each.
    opt = torch.optim.Adam([w for p in priors.values() for w in p.parameters()], lr=sk.lr)
    for p in priors:
        curves[f"prior {p} train"], curves[f"prior {p} held"] = [], []
    checkpoints = eval_steps(sk.prior_steps)
    bar = tqdm(range(sk.prior_steps), desc=f"{name} priors", mininterval=1.0)
    for step in bar:
        losses = {}
        for p, data in prior_data.items():
            idx = torch.as_tensor(rng.integers(0, len(data["obs"]), sk.batch_size))
            losses[p] = nets.prior_loss(priors[p], data["obs"][idx], data["q_mean"][idx], data["q_log_std"][idx])
        opt.zero_grad(set_to_none=True)
        sum(losses.values()).backward()
        opt.step()
        for p, v in losses.items():
            curves[f"prior {p} train"].append((step, v.item()))
            if step in checkpoints:
                with torch.no_grad():
                    h = held_prior_data[p]
                    curves[f"prior {p} held"].append((step, nets.prior_loss(priors[p], h["obs"], h["q_mean"],
                                                                            h["q_log_std"]).item()))
        bar.set_postfix(nll=f"{np.mean([v.item() for v in losses.values()]):.2f}", refresh=False)
    return {p: nets.frozen(prior) for p, prior in priors.items()}


def train_bc(sk, obs_scale, name, pooled_train, pooled_held, rng, curves):
    """3. The BC policy (bc_sac's start): tanh Gaussian ML on the pooled prior transitions."""
    act_dim, obs_dim = pooled_train["actions"].shape[-1], pooled_train["obs"].shape[-1]
    # hidden sizes = skills.bc_hidden, which must equal the flat SAC actor's so bc_sac loads it as is
    bc = nets.SquashedGaussianActor(obs_dim, act_dim, sk.bc_hidden, in_scale=obs_scale)
    opt = torch.optim.Adam(bc.parameters(), lr=sk.lr)
    u_train = torch.atanh(pooled_train["t_act"].clamp(-sk.bc_action_clip, sk.bc_action_clip))
    u_held = torch.atanh(pooled_held["t_act"].clamp(-sk.bc_action_clip, sk.bc_action_clip))
    curves["BC train"], curves["BC held"] = [], []
    checkpoints = eval_steps(sk.bc_steps)
    bar = tqdm(batches(len(u_train), sk.batch_size, sk.bc_steps, rng), total=sk.bc_steps,
               desc=f"{name} BC", mininterval=1.0)
    for step, idx in enumerate(bar):
        mean, log_std = bc(pooled_train["t_obs"][idx])
        loss = nets.gaussian_nll(u_train[idx], mean, log_std).mean()  # the tanh Jacobian is data-only
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        curves["BC train"].append((step, loss.item()))
        if step in checkpoints:
            with torch.no_grad():
                mean, log_std = bc(pooled_held["t_obs"])
                curves["BC held"].append((step, nets.gaussian_nll(u_held, mean, log_std).mean().item()))
        bar.set_postfix(nll=f"{loss.item():.3f}", refresh=False)
    return bc, u_held


# ---- the restarts (skills.model_restarts): each from its own seed, the best by rollouts kept ----
def train_restarts(cfg, domain, name, tasks, train, held, restart0):
    """restart0 (VAE, priors, curves) and skills.model_restarts - 1 more, each seeded by restart_seed; (the kept
    one's index, restarts.csv's rows or None with one restart)."""
    sk, obs_scale = cfg.skills, domain.obs_scale(cfg.env)
    pooled_train, pooled_held = pooled(train, tasks), pooled(held, tasks)
    restarts = [restart0]
    for r in range(1, sk.model_restarts):
        artifacts.seed_everything(restart_seed(cfg.seed, name, r))
        rng_r, curves_r = np.random.default_rng(restart_seed(cfg.seed, name, r)), {}
        vae_r = train_vae(sk, obs_scale, f"{name} restart {r}", pooled_train, pooled_held, rng_r, curves_r)
        priors_r = train_priors(sk, obs_scale, f"{name} restart {r}", vae_r, tasks, name.startswith("oracle_"),
                                train, held, rng_r, curves_r)
        restarts.append((vae_r, priors_r, curves_r))
    if len(restarts) == 1:
        return restarts, 0, None
    return restarts, *select_restart(cfg, domain, name, tasks, restarts)


def select_restart(cfg, domain, name, tasks, restarts):
    """The restart whose worst own prior (each task's prior alone on its task, at its mean skill; an oracle's
    one prior on its target) succeeds most over skills.selection_episodes episodes whose reset seeds no gate,
    evaluation or stage-05 rollout uses; ties keep the earlier restart. The pooled prior is not judged (no task
    is its own). Returns (index, rows of restarts.csv)."""
    seeds = artifacts.selection_reset_seeds(cfg.seed, cfg.skills.selection_episodes)
    rows = []
    for task in tasks:
        env = domain.make_env(task, cfg.env)
        for r, (vae, priors, _) in enumerate(restarts):
            act = rollout.prior_actor(dict(vae=vae, priors=priors), task)
            rows.append(dict(model=name, restart=r, seed=restart_seed(cfg.seed, name, r), prior=task,
                             success=rollout.success_rate(env, act, seeds)))
        env.close()
    table = pd.DataFrame(rows)
    chosen, worst = skill_fit.best_restart(table)
    table["chosen"] = table["restart"] == chosen
    print(f"[{name}] restarts' worst own prior over {len(seeds)} selection episodes: "
          + ", ".join(f"{r}: {v:.2f}" for r, v in worst.items()) + f"; keeping restart {chosen}")
    return chosen, table


# ---- metrics on the held-out episodes, and the loss curves ----
def model_metrics(cfg, domain, name, tasks, model, train, held, bc=None, u_held=None):
    """(rows of metrics.csv, fit_windows.csv) of a trained model (vae, priors) and its BC policy, if it has one."""
    (vae, priors), sk, channels = model, cfg.skills, fit_channels(domain)
    pooled_train, pooled_held = pooled(train, tasks), pooled(held, tasks)
    rows = []
    add = lambda metric, value, prior="", data="": rows.append(
        dict(model=name, metric=metric, prior=prior, data=data, value=float(value)))
    mean_sequence = pooled_train["actions"].mean(0)  # the trivial baseline: one fixed H-step sequence
    with torch.no_grad():
        for task in tasks + (["all"] if len(tasks) > 1 else []):
            h = pooled_held if task == "all" else held[task]
            q_mean, q_log_std = vae.encode(h["actions"], h["states"])
            rec = ((vae.decode(q_mean, h["states"]) - h["actions"]) ** 2).mean().item()  # from the mean of q
            base = ((mean_sequence - h["actions"]) ** 2).mean().item()
            zeros = torch.zeros_like(q_mean)
            add("rec_mse", rec, data=task)
            add("baseline_mse", base, data=task)
            add("rec_ratio", rec / base, data=task)
            add("kl", nets.gaussian_kl(q_mean, q_log_std, zeros, zeros).mean(), data=task)
        # NLL matrix: E_{z~q(z|a)}[-log p_i(z|s)] of prior i on held-out windows of task j (nats);
        # N(0, I) is the reference an uninformative prior would score.
        for task in tasks:
            h = held[task]
            for p, prior in priors.items():
                add("prior_nll", nets.prior_loss(prior, h["obs"], h["q_mean"], h["q_log_std"]), prior=p, data=task)
            zeros = torch.zeros_like(h["q_mean"])
            unit = (nets.gaussian_kl(h["q_mean"], h["q_log_std"], zeros, zeros)
                    + nets.gaussian_entropy(h["q_log_std"])).mean()
            add("prior_nll", unit, prior="N(0,I)", data=task)
            if len(tasks) > 1:  # is the task's own prior the best of the per-task priors on its data?
                nll = {p: nets.prior_loss(priors[p], h["obs"], h["q_mean"], h["q_log_std"]).item() for p in tasks}
                add("own_prior_best", min(nll, key=nll.get) == task, prior=task, data=task)
        fit = fit_windows(vae, priors, tasks, train, held, channels)
        for prior, split, metric, value in skill_fit.fit_rows(fit, channels, sk.fit_min_channel_sum):
            add(f"{metric}_{split}", value, prior=prior, data="all" if prior == "pooled" else prior)
        if bc is not None:
            mean, log_std = bc(pooled_held["t_obs"])
            add("bc_nll", -nets.squashed_log_prob(u_held, mean, log_std).mean(), data="all")
            add("bc_mse", ((torch.tanh(mean) - pooled_held["t_act"]) ** 2).mean(), data="all")
            baseline = ((pooled_train["t_act"].mean(0) - pooled_held["t_act"]) ** 2).mean()
            add("bc_baseline_mse", baseline, data="all")
    add("train_windows", len(pooled_train["actions"]), data="all")
    add("held_out_windows", len(pooled_held["actions"]), data="all")
    return rows, fit


def save_loss_figure(name, curves, with_bc, path):
    """Train losses every step (thin), held-out ~40 points (thick): the VAE, the priors and the BC policy."""
    panels = [("VAE", "VAE reconstruction MSE", True), ("prior", "skill priors: NLL of z ~ q (nats)", False)]
    if with_bc:
        panels.append(("BC", "BC policy: NLL of atanh(a)", False))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.4))
    for ax, (prefix, title, log_y) in zip(axes, panels):
        for i, train_key in enumerate(k for k in curves if k.startswith(prefix) and k.endswith(" train")):
            label = train_key[len(prefix):-len(" train")].strip() or "train"
            steps, values = zip(*curves[train_key])
            ax.plot(steps, values, lw=0.4, alpha=0.4, color=f"C{i}")
            steps, values = zip(*curves[train_key.replace(" train", " held")])
            held_label = f"{label} (held-out)" if label != "train" else "held-out"
            ax.plot(steps, values, lw=1.6, color=f"C{i}", label=held_label)
        ax.plot([], [], lw=0.4, color="gray", label="train batches (thin)")
        ax.set_title(f"{name}: {title}", fontsize=9)
        ax.set_xlabel("gradient step")
        if log_y:
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    artifacts.save_figure(path, fig)
    plt.close(fig)


# ---- one model, then the table of every model ----
def train_model(cfg, domain, name, tasks, model_dir, stamp):
    """Train, select, measure and save one model; its fingerprint is written last (the completion marker)."""
    sk, obs_scale, is_oracle = cfg.skills, domain.obs_scale(cfg.env), name.startswith("oracle_")
    # Seeded by (seed, model name) alone, so a model is the same whether trained alone (--case) or not.
    model_seed = restart_seed(cfg.seed, name, 0)
    artifacts.seed_everything(model_seed)
    rng = np.random.default_rng(model_seed)
    print(f"[{name}] demos of {', '.join(tasks)}; seed {model_seed}")
    train, held = load_windows(cfg, tasks)
    pooled_train, pooled_held = pooled(train, tasks), pooled(held, tasks)

    curves = {}  # name -> list of (step, value); "held" curves are on the held-out windows
    vae = train_vae(sk, obs_scale, name, pooled_train, pooled_held, rng, curves)
    priors = train_priors(sk, obs_scale, name, vae, tasks, is_oracle, train, held, rng, curves)
    bc, u_held, bc_curves = None, None, {}
    if name in cfg.cases:  # the BC policy of bc_sac: the grid's cases only
        bc, u_held = train_bc(sk, obs_scale, name, pooled_train, pooled_held, rng, bc_curves)
        artifacts.save_torch(model_dir / layout.BC_POLICY, {"actor": nets.packed(bc)})
    restarts, chosen, restart_table = train_restarts(cfg, domain, name, tasks, train, held, (vae, priors, curves))
    if restart_table is not None:
        artifacts.save_csv(model_dir / "restarts.csv", restart_table, checked=True)
    else:  # an earlier training's table would describe another model
        for stale in (model_dir / "restarts.csv", model_dir / "restarts.csv.sha256"):
            stale.unlink(missing_ok=True)
    vae, priors, curves = restarts[chosen]
    encode_windows(vae, tasks, train, held)  # the kept VAE's encodings, for the metrics below
    artifacts.save_torch(model_dir / layout.SKILL_MODEL, nets.skill_model_blob(vae, priors, tasks))

    rows, fit = model_metrics(cfg, domain, name, tasks, (vae, priors), train, held, bc, u_held)
    save_loss_figure(name, {**curves, **bc_curves}, bc is not None, model_dir / "losses.png")
    artifacts.save_csv(model_dir / "metrics.csv", pd.DataFrame(rows), checked=True)
    artifacts.save_csv(model_dir / "fit_windows.csv", fit, checked=True)
    artifacts.save_config(cfg, model_dir, announce=False, sections=MADE_FROM)
    artifacts.mark_complete(model_dir, stamp)  # last: marks the model complete


def print_model_metrics(t, m):
    """One model's held-out metrics, as the stage prints them."""
    print(f"\n== {m} (held-out episodes) ==")
    vae_part = t[t["metric"].isin(["rec_mse", "baseline_mse", "rec_ratio", "kl"])]
    print(vae_part.pivot(index="data", columns="metric", values="value").to_string(float_format="%.4g"))
    nll = t[t["metric"] == "prior_nll"].pivot(index="prior", columns="data", values="value")
    print("prior NLL (rows: prior, columns: held-out data of task; nats):")
    print(nll.to_string(float_format="%.3f"))
    best = t[t["metric"] == "own_prior_best"]
    if len(best):
        print("own prior best on its data: " + ", ".join(f"{r.data}={'yes' if r.value else 'no'}"
                                                        for r in best.itertuples()))
    fit = t[t["metric"].str.match(r"(fit|replay)_")]
    if len(fit):
        print("fit of the priors on their training / held-out windows (mprrl/learners/skill_fit.py):")
        print(fit.pivot(index="prior", columns="metric", values="value").to_string(float_format="%.3f"))
    bc_part = t[t["metric"].str.startswith("bc_")]
    if len(bc_part):
        print("BC: " + ", ".join(f"{r.metric}={r.value:.4g}" for r in bc_part.itertuples()))


def write_metrics_table(out_dir, models):
    """skills/metrics.csv, the stage's make target: every model's metrics, written last and only when all exist."""
    missing = [m for m in models if not artifacts.is_intact(out_dir / m / "metrics.csv")]
    tables = [artifacts.read_csv(out_dir / m / "metrics.csv", MADE_BY, keep_default_na=False,
                                 na_values={"value": [""]}) for m in models if m not in missing]
    metrics = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    for m in dict.fromkeys(metrics["model"]) if len(metrics) else []:
        print_model_metrics(metrics[metrics["model"] == m], m)
    if missing:
        print(f"\nnot writing skills/metrics.csv: models not trained yet: {', '.join(missing)} "
              f"(run without --case to train them)")
    else:
        artifacts.save_csv(out_dir / "metrics.csv", metrics)
        print(f"\nwrote {out_dir / 'metrics.csv'}")


def main(cfg, args):
    domain, models = domains.get(cfg.domain), models_of(cfg)
    torch.set_num_threads(cfg.torch_threads)
    if args.case != "all" and args.case not in config.model_cases(cfg):
        artifacts.fail(f"--case {args.case}: not a case of params.yaml (cases, card_cases: "
                       f"{', '.join(config.model_cases(cfg))})")
    selected = [m for m in models if args.case == "all" or m in (args.case, f"oracle_{args.case}")]
    for name in selected:  # check every input before any work
        for task in models[name]:
            artifacts.require(demo_path(cfg, task), "01_collect_demos.py (make demos)")
    out_dir = artifacts.stage_dir(cfg, "skills")
    artifacts.save_config(cfg, out_dir, sections=MADE_FROM)
    for name in selected:
        model_dir, stamp = artifacts.stage_dir(cfg, "skills", name), fingerprint(cfg, domain, name, models[name])
        if not args.force and artifacts.is_up_to_date(model_dir, stamp):
            print(f"[{name}] up to date (inputs and settings unchanged), skipping; --force retrains")
            continue
        train_model(cfg, domain, name, models[name], model_dir, stamp)
    write_metrics_table(out_dir, models)


if __name__ == "__main__":
    args, cfg = parse_args()
    main(cfg, args)
