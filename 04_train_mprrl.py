"""Stage 04: RL on each case's target task with every method (MPR-RL and its baselines).

For each case (target task, with its three prior tasks), method and seed. The methods are listed,
with what each one is, in mprrl/methods.py METHODS:
  mprrl_*         skill-space SAC regularised towards each prior task's skill prior with task
                  weights (adaptive softmax / hard-max one-hot of a discriminator, or uniform 1/m),
                  by the paper's weighted KL or (_pp) the KL to the weighted product prior; the
                  discriminator is the demo-trained one or (_dyn) the dynamics one; beyond the paper,
                  a Bayes filter over the dynamics discriminator (_bayes_w), the domain's privileged
                  oracle weights (_oracle_w, a diagnostic), and weights w(s) of a net trained across
                  episodes on the dynamics discriminator's evidence-to-go (_evidence_w) or local evidence
                  (_learned_w), or w(s) read from the agent's critic (_critic_w); for these the weights of every
                  SAC batch are recomputed from w(s), w(s')
  aspire          the peer ASPiRe's adaptive weight module (a net w(s) trained on the critic's value of the composite
                  prior, a step after every SAC update) inside the mprrl learner
  spirl           skill-space SAC, one prior: the case's pooled prior (m = 1)
  spirl_oracle    skill-space SAC with the target task's own skill model and prior (m = 1)
  sac             flat SAC on the env's action from scratch (target entropy rl.target_entropy, -8: the peg's -|A|)
  bc_sac          flat SAC whose actor starts from the case's BC policy
  *_wps           (beyond the paper) an mprrl or aspire row whose pi(z|s) starts at the weighted prior: the w-weighted
                  product pi* of the priors at s plus a residual MLP that starts at zero (nets.WeightedPriorPolicy),
                  regularised by KL(pi || pi*)
Skill-space methods: pi(z|s) picks a skill z every H actions, the skill decoder turns it into H
actions, the high-level reward is their sum (a skill ends early if the episode ends), and the task
weights come from the method's weight rule (mprrl/learners/weights.py): set at an episode's start, updated from
each skill's transitions for the next (the paper's: uniform at the start, then the last skill's D).

Outputs per run in artifacts_dir/rl/<case>/<method>/seed<k>/: progress.csv (one row per training
episode, with the learner's mean losses, Q, alpha, divergence and floor over its updates; _wps rows also
kl_weighted_prior, the episode's mean KL(pi(.|s) || pi*(.|s)), 0 until the first update; on a domain with
oracle_weights, w_oracle_agreement: the episode's mean over its skills of sum_i w_i(s) oracle_i(s), for methods
with one prior per task (NaN for the rest), a diagnostic only: the oracle never acts or trains; aspire rows also
weight_loss and weight_lambda, the weight module's loss and its penalty's lambda_t), eval.csv
(deterministic-policy evaluations on rl.eval_episodes fixed reset seeds), config.yaml, checkpoint.pt
(every rl.checkpoint_period episodes: a killed run resumes from it and ends with the same numbers; its
digest checkpoint.pt.sha256 is checked on load, and a corrupt or truncated one is reported and the run
restarts from scratch), and summary.json last. progress.csv and eval.csv have digests beside them too. A
run with summary.json whose files match their digests is skipped unless --force (then it restarts from
scratch); a finished run's files are deleted only once every input of its rerun has loaded.

The run store (mprrl/infra/run_store.py): a finished run's progress.csv, eval.csv and summary.json are copied, with
their digests and the run's provenance.json (fingerprints, commit, CPU, torch/MKL, wall time, date), into
results_dir/runs/<case>/<method>/seed<k>/, which is committed with the results. A run the store holds with
today's fingerprint counts as done without --force: its tables are copied into artifacts_dir (no checkpoint.pt)
and it is skipped, so a grid can be finished over several sittings or machines. The fingerprint hashes the
run's input models, so they must exist (make rl makes them first).

  python 04_train_mprrl.py                                   # every case, method, seed
  python 04_train_mprrl.py --case hexagon --method mprrl_adaptive --seed 0
  python 04_train_mprrl.py --list-runs                       # case/method/seedK per line (Makefile)
  python 04_train_mprrl.py --launcher ray [--address ADDR]   # one Ray task per run (mprrl/tools/cluster.py)
"""
import argparse
import json
import math
import random
import sys
import time
from pathlib import Path

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import config

if __name__ == "__main__":
    config.check_cli()  # a bad setting exits 2 here, in about a second, before torch and the simulators load

from mprrl.methods import (METHODS, RL_METHODS, alpha_bound, diagnostic_inputs, method_inputs,
                           oracle_diagnostic, weight_rule)
import numpy as np
import pandas as pd
import torch
from tqdm import tqdm

from mprrl import domains, loading
from mprrl.infra import artifacts, layout, run_store
from mprrl.learners import fastmlp, nets, sac, weights

METHODS = METHODS
# What each learner's update() returns that progress.csv logs (episode means over its updates).
LEARNER_LOGS = {"skill": ("critic_loss", "q", "actor_loss", "divergence", "floor"),
                "flat": ("critic_loss", "q", "actor_loss", "entropy")}
RULE_LOGS = ("weight_loss", "weight_lambda")  # a weight rule that learns by the critic (aspire): its loss, lambda_t


# ---- command line ----
parser = config.make_parser(__doc__)
parser.add_argument("--case", default="all", help="target task of the case to run (a key of `cases`), or all")
parser.add_argument("--method", default="all", help=f"one of {', '.join(RL_METHODS)}, or all (rl.methods)")
parser.add_argument("--seed", default="all", help="seed index k (0..rl.seeds-1), or all")
parser.add_argument("--list-runs", action="store_true", help="print the selected runs as case/method/seedK and exit")
parser.add_argument("--force", action="store_true",
                    help="rerun complete runs (summary.json present) from scratch; an incomplete run always resumes "
                         "from its checkpoint.pt if that was made with the same config (delete it to restart)")
parser.add_argument("--stop-after-episodes", type=int, default=None, help=argparse.SUPPRESS)  # tests: simulate a kill
parser.add_argument("--launcher", choices=("local", "ray"), default="local",
                    help="local: the selected runs one after another in this process; ray: one Ray task "
                         "per run (needs requirements-cluster.txt)")
parser.add_argument("--address", default=None,
                    help="with --launcher ray: the Ray cluster to run on (host:port, or auto); without it Ray "
                         "starts on this machine's cores")


def select_runs(cfg, args):
    """[(case, method, k)] chosen by --case/--method/--seed (each may be 'all'); a method whose weight rule
    the run cannot have is a config error (check_rules)."""
    if args.seed != "all" and not args.seed.isdigit():
        artifacts.fail(f"--seed {args.seed}: expected a seed index 0, 1, ... or all")
    if args.case != "all" and args.case not in cfg.cases:
        artifacts.fail(f"--case {args.case}: not a case of params.yaml (cases: {', '.join(cfg.cases)})")
    if args.method != "all" and args.method not in RL_METHODS:
        artifacts.fail(f"--method {args.method}: unknown (methods: {', '.join(RL_METHODS)})")
    pick = lambda choice, cast=str: None if choice == "all" else [cast(choice)]
    runs = config.grid_runs(cfg, pick(args.case), pick(args.method), pick(args.seed, int))
    check_rules(cfg, dict.fromkeys(c for c, _, _ in runs), dict.fromkeys(m for _, m, _ in runs))
    return runs


def check_rules(cfg, cases, methods):
    """Each method's weight rule exists, and a privileged one (oracle) has the domain's oracle_weights hook with a
    rule for every case: else a config error (exit 2) before anything is written."""
    for m in methods:
        rule = METHODS[m].weights
        if rule is not None and rule not in weights.RULES:
            config_error(f"method {m}: unknown weight rule {rule!r} (rules: {', '.join(weights.RULES)})")
        if rule != "oracle":
            continue
        domain = domains.get(cfg.domain)
        if not hasattr(domain, "oracle_weights"):
            config_error(f"method {m} needs privileged oracle weights, which domain {cfg.domain!r} does not "
                         "define (mprrl/domains/<name>/domain.py oracle_weights); leave it out of rl.methods there")
        for c in cases if not hasattr(domain, "oracle_inputs") else ():  # one read from artifacts: later, checked
            if domain.oracle_weights(cfg, c) is None:
                config_error(f"method {m}: domain {cfg.domain!r} has no oracle weights for case {c} "
                             f"(priors {cfg.cases[c]})")


def config_error(message):
    print(f"config error: {message}", file=sys.stderr)
    sys.exit(2)


# ---- what each method loads (and only that: docs/method.md, "The data-use rule") ----
def run_settings(cfg, case, method, k):
    """What a run's numbers depend on besides its input models: (settings, code files).

    rl.seeds and rl.methods only choose runs, so they are left out, and so are a weight rule's own settings
    (weights.RULE_KEYS) but for the methods with that rule; plots, skills etc. reach a run only through the model
    files, whose bytes are hashed.
    What the method is (METHODS) and its alpha bound are settings too; mprrl/methods.py, which defines both and
    builds the run's weight rule, is hashed as code."""
    rule = METHODS[method].weights
    own = weights.RULE_KEYS.get(rule, ())
    others = [key for keys in weights.RULE_KEYS.values() for key in keys if key not in own]  # other rules' settings
    rl = {key: v for key, v in cfg.rl.items() if key not in ("seeds", "methods", *others)}
    settings = {"seed": cfg.seed, "case": case, "priors": cfg.cases[case], "method": method, "k": k,
                "env": cfg.env.to_dict(), "rl": rl, "method_spec": METHODS[method].as_dict(),
                "max_alpha": alpha_bound(cfg.rl, method)}
    code = [__file__, sac.__file__, fastmlp.__file__, nets.__file__, weights.__file__,
            domains.__file__, sys.modules[weight_rule.__module__].__file__]  # methods.py builds the run's rule
    domain = domains.get(cfg.domain)
    # what oracle_weights runs: the oracle method's weights, and every per-task method's w_oracle_agreement column
    oracle = domain.CODE["oracle"] if rule == "oracle" or oracle_diagnostic(domain, method) else []
    features = domain.CODE.get("features", []) if rule in weights.LEARNING_RULES else []  # weight_features
    return settings, code + domain.CODE["env"] + list(dict.fromkeys(oracle + features))


def settings_fingerprint(cfg, case, method, k):
    """The settings-and-code half of a run's fingerprint: computable without artifacts (the run store keeps it,
    so a checkout without the models can still tell a stale stored run)."""
    return artifacts.fingerprint(*run_settings(cfg, case, method, k))


def run_inputs(cfg, case, method):
    """The files a run reads: the method's inputs (each must exist), and those of its diagnostics that do."""
    optional = [p for p in diagnostic_inputs(cfg, case, method) if Path(p).exists()]
    return [artifacts.require(p) for p in method_inputs(cfg, case, method)] + optional


def run_fingerprint(cfg, case, method, k):
    """Hash of what a run's numbers depend on: settings, the models it reads, the code."""
    settings, code = run_settings(cfg, case, method, k)
    return artifacts.fingerprint(settings, code + run_inputs(cfg, case, method))


def input_digests(cfg, case, method):
    """{path under artifacts_dir: SHA-256} of the models a run reads (for its provenance)."""
    return {str(p.relative_to(cfg.artifacts_dir)): run_store.sha256(p.read_bytes())
            for p in run_inputs(cfg, case, method)}


def load_method(cfg, case, method):
    """The frozen models a method acts with. Nothing else is opened (tests run each method with
    only its allowed artifacts present)."""
    skills, spec = Path(cfg.artifacts_dir) / "skills", METHODS[method]
    if method == "sac":
        return {}
    if method == "bc_sac":
        actor = loading.bc_policy(artifacts.require(skills / case / layout.BC_POLICY))
        if actor.hidden != list(cfg.rl.actor_hidden):
            artifacts.fail(f"the BC policy has hidden sizes {actor.hidden} but rl.actor_hidden is "
                           f"{cfg.rl.actor_hidden}; they must match (skills.bc_hidden = rl.actor_hidden)")
        return {"bc_actor": actor}
    if spec.priors == "oracle":  # the target task's own skill model: the only method that sees its demos
        model = loading.skill_model(artifacts.require(skills / f"oracle_{case}" / layout.SKILL_MODEL))
        return {"vae": model["vae"], "priors": [model["priors"][case]], "init_prior": model["priors"][case],
                "horizon": model["horizon"], "latent_dim": model["latent_dim"]}
    model = loading.skill_model(artifacts.require(skills / case / layout.SKILL_MODEL))
    if list(model["prior_shapes"]) != list(cfg.cases[case]):
        artifacts.fail(f"skills/{case}/skill_model.pt has prior tasks {model['prior_shapes']}, params.yaml "
                       f"cases.{case} = {cfg.cases[case]}: rerun stage 02")
    out = {"vae": model["vae"], "init_prior": model["priors"]["pooled"],
           "horizon": model["horizon"], "latent_dim": model["latent_dim"]}
    if spec.priors == "pooled":
        out["priors"] = [model["priors"]["pooled"]]
        return out
    out["priors"] = [model["priors"][s] for s in cfg.cases[case]]
    if spec.discriminator:
        path = layout.discriminator_path(cfg, case, spec.discriminator)
        disc, disc_shapes = loading.discriminator(artifacts.require(path))
        if list(disc_shapes) != list(cfg.cases[case]):
            artifacts.fail(f"{path} has prior tasks {disc_shapes}, params.yaml cases.{case} = "
                           f"{cfg.cases[case]}: rerun stage 03")
        out["discriminator"] = disc
    return out


def make_agent(cfg, method, models):
    r, domain = cfg.rl, domains.get(cfg.domain)
    OBS_SCALE, ACT_DIM = domain.obs_scale(cfg.env), domain.ACT_DIM
    OBS_DIM = len(OBS_SCALE)  # the observation under these settings (peg: env.observe_setpoint adds 4)
    common = dict(obs_dim=OBS_DIM, critic_hidden=r.critic_hidden, in_scale=OBS_SCALE, gamma=r.gamma, tau=r.tau,
                  critic_lr=r.critic_lr, actor_lr=r.actor_lr, init_alpha=r.init_alpha)
    if METHODS[method].learner == "flat":
        actor = nets.SquashedGaussianActor(OBS_DIM, ACT_DIM, r.actor_hidden, in_scale=OBS_SCALE)
        if method == "bc_sac":
            actor.load_state_dict(models["bc_actor"].state_dict())
        agent = sac.FlatSAC(actor, act_dim=ACT_DIM, target_entropy=r.target_entropy, alpha_lr=r.alpha_lr, **common)
        return agent, sac.FlatSAC.buffer_fields(OBS_DIM, ACT_DIM)
    init = models["init_prior"]
    if METHODS[method].start == "weighted_prior":  # pi* of the weights and priors at s + a residual MLP (zero)
        policy = nets.WeightedPriorPolicy(init.in_dim, init.out_dim, r.residual_hidden, in_scale=OBS_SCALE,
                                          min_log_std=r.policy_min_log_std)
    else:  # pi(z|s) has the prior's architecture; SPiRL initialises it from the prior
        policy = nets.GaussianMLP(init.in_dim, init.out_dim, init.hidden, in_scale=OBS_SCALE,
                                  min_log_std=r.policy_min_log_std)  # the prior's weights, its own log-std floor
        if r.policy_init == "prior":
            policy.load_state_dict(init.state_dict())
    policy.requires_grad_(True).train()
    agent = sac.SkillSAC(policy, latent_dim=models["latent_dim"], target_divergence=r.target_divergence,
                         max_alpha=alpha_bound(r, method),
                         regularizer=METHODS[method].regularizer, alpha_target=r.alpha_target,
                         alpha_lr=r.skill_alpha_lr, **common)
    return agent, sac.SkillSAC.buffer_fields(OBS_DIM, models["latent_dim"], len(models["priors"]))


# ---- one episode of each kind ----
def episode_info(env, info):
    """What stage 04 logs of an episode's last step besides success (env.EPISODE_INFO, e.g. the peg's depth)."""
    return {key: float(info[key]) for key in env.EPISODE_INFO}


def as_batch(obs):
    return torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)


def prior_stats(models, obs):
    """Every prior's Gaussian at s: (mean [m, nz], log_std [m, nz])."""
    out = [p(as_batch(obs)) for p in models["priors"]]
    return torch.cat([o[0] for o in out]), torch.cat([o[1] for o in out])


def choose_skill(policy, obs, p_mean, p_log_std, w):
    """z ~ pi(.|s) with its mean and log std, and the KL from pi(.|s) to the weighted prior pi* at s (None unless
    the policy starts there: it reads the priors' Gaussians and the weights at s)."""
    if not isinstance(policy, nets.WeightedPriorPolicy):
        return (*policy.sample(as_batch(obs)), None)
    prior_at_s = p_mean[None], p_log_std[None], torch.as_tensor(w)[None]
    z, mean, log_std = policy.sample(as_batch(obs), *prior_at_s)
    return z, mean, log_std, float(nets.gaussian_kl(mean, log_std, *nets.product_prior(*prior_at_s)))


@torch.no_grad()
def skill_episode(env, agent, models, reset_seed, buffer=None, deterministic=False, on_step=None,
                  time_limit_done=False):
    """Run one episode choosing a skill every H actions; store high-level transitions in `buffer`.

    time_limit_done: the last transition of a truncated episode is stored as done (SPiRL's sampler),
    so the critic does not bootstrap past the time limit. on_step() is called after each stored
    transition (the updates). Returns the episode's stats."""
    rule, oracle = models["rule"], models.get("oracle_diagnostic")
    obs, info = env.reset(seed=reset_seed)
    w = rule.reset(obs)  # the paper's rules: uniform at an episode's start
    p_mean, p_log_std = prior_stats(models, obs)
    ep_return, ep_steps, done, ws, kls, star_kls, agreements = 0.0, 0, False, [], [], [], []
    while not done:
        z, mean, log_std, star_kl = choose_skill(agent.policy, obs, p_mean, p_log_std, w)
        star_kls.append(star_kl)
        if deterministic:
            z = mean
        kls.append(float(sac.weighted_kl(sac.prior_kls(mean, log_std, p_mean[None], p_log_std[None]),
                                         torch.as_tensor(w)[None])))
        ws.append(w)
        if oracle is not None:  # the diagnostic: the weights' mass on the oracle's prior at the skill's start
            agreements.append(float(np.dot(w, oracle(obs))))
        skill = nets.skill_policy(models["vae"], z)  # open loop, or closed loop at each step's observation
        skill_obs, actions, skill_next = [], [], []
        skill_return, next_obs = 0.0, obs
        for k in range(models["horizon"]):  # the skill; it ends early if the episode does
            skill_obs.append(next_obs)
            actions.append(skill(next_obs, k))
            next_obs, reward, terminated, truncated, info = env.step(actions[-1])
            skill_next.append(next_obs)
            skill_return += reward
            ep_steps += 1
            if terminated or truncated:
                done = True
                break
        next_w = rule.update(np.array(skill_obs), np.array(actions), np.array(skill_next))  # for the next skill
        next_p_mean, next_p_log_std = prior_stats(models, next_obs)
        if buffer is not None:
            stored_done = terminated or (truncated and time_limit_done)
            buffer.add(obs=obs, z=z[0], reward=skill_return, next_obs=next_obs, done=float(stored_done), w=w,
                       next_w=next_w, prior_mean=p_mean, prior_log_std=p_log_std,
                       next_prior_mean=next_p_mean, next_prior_log_std=next_p_log_std)
            if on_step is not None:
                on_step(1)
        ep_return += skill_return
        obs, w, p_mean, p_log_std = next_obs, next_w, next_p_mean, next_p_log_std
    return {"return": ep_return, "steps": ep_steps, "success": bool(info["success"]), **episode_info(env, info),
            "w": np.mean(ws, axis=0), "kl": float(np.mean(kls)),
            "kl_weighted_prior": None if star_kls[0] is None else float(np.mean(star_kls)),
            "w_oracle_agreement": float(np.mean(agreements)) if agreements else math.nan}


@torch.no_grad()
def flat_episode(env, agent, reset_seed, buffer=None, deterministic=False, random_actions=False, on_step=None):
    """One episode of the flat policy (uniformly random actions during sac's warm-up)."""
    obs, info = env.reset(seed=reset_seed)
    ep_return, ep_steps, done = 0.0, 0, False
    while not done:
        if random_actions:
            a = torch.rand(env.action_space.shape[0]) * 2 - 1  # torch's RNG: saved in checkpoints like the rest
        elif deterministic:
            a = agent.actor.act(as_batch(obs))[0]
        else:
            a = agent.actor.sample(as_batch(obs))[0][0]
        next_obs, reward, terminated, truncated, info = env.step(a.numpy())
        if buffer is not None:
            buffer.add(obs=obs, act=a, reward=reward, next_obs=next_obs, done=float(terminated))
            if on_step is not None:
                on_step(1)
        obs, ep_return, ep_steps = next_obs, ep_return + reward, ep_steps + 1
        done = terminated or truncated
    return {"return": ep_return, "steps": ep_steps, "success": bool(info["success"]), **episode_info(env, info),
            "w": None, "kl": math.nan}


def evaluate(cfg, env, agent, method, models):
    """Deterministic policy on the fixed evaluation seeds: (success rate, mean return)."""
    results = []
    with weights.frozen(models.get("rule")):  # a learning rule acts but neither stores nor learns
        for reset_seed in artifacts.eval_reset_seeds(cfg.seed, cfg.rl.eval_episodes):
            if METHODS[method].learner == "flat":
                results.append(flat_episode(env, agent, reset_seed, deterministic=True))
            else:
                results.append(skill_episode(env, agent, models, reset_seed, deterministic=True))
    return float(np.mean([r["success"] for r in results])), float(np.mean([r["return"] for r in results]))


def replay_batch(buffer, batch_size, fresh_rule=None):
    """A replay batch; with fresh_rule (weights.FRESH_RULES: its w(s) moves as its net or the critic learns)
    its w and next_w are today's w(s) and w(s'), not those stored at collection. The paper's rules pass None."""
    b = buffer.sample(batch_size)
    if fresh_rule is not None:
        b["w"], b["next_w"] = fresh_rule.batch_weights(b)
    return b


# ---- checkpoints: everything a resumed run needs to continue exactly ----
def save_checkpoint(path, agent, buffer, rule, state, stamp):
    """rule: the skill-space method's weight rule (its state across episodes), None for flat SAC."""
    artifacts.save_torch_checked(path, {"agent": agent.state_dict(), "buffer": buffer.state_dict(), **state,
                                        "rule": None if rule is None else rule.state_dict(), "fingerprint": stamp,
                                        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                                                "python": random.getstate()}})


def load_checkpoint(ckpt, agent, buffer, rule):
    agent.load_state_dict(ckpt["agent"])
    buffer.load_state_dict(ckpt["buffer"])
    if rule is not None:
        rule.load_state_dict(ckpt["rule"])
    torch.set_rng_state(ckpt["rng"]["torch"])
    np.random.set_state(ckpt["rng"]["numpy"])
    random.setstate(ckpt["rng"]["python"])
    return {k: ckpt[k] for k in ("episode", "env_steps", "updates", "progress", "evals", "wall_time")}


def write_tables(run_dir, progress, evals):
    artifacts.save_csv(run_dir / "progress.csv", pd.DataFrame(progress), checked=True)
    artifacts.save_csv(run_dir / "eval.csv", pd.DataFrame(evals, columns=["episode", "env_steps", "eval_success_rate",
                                                                          "eval_return"]), checked=True)


# ---- one run ----
def train_run(cfg, case, method, k, force=False, stop_after=None):
    """One run: skipped where it is complete (in artifacts_dir or in the run store with today's fingerprint), else
    trained from its checkpoint or from scratch. Its summary.json is written last, then its copy in the run store.
    Returns the summary, or None if it stopped early (stop_after episodes)."""
    run, run_dir = (case, method, k), layout.run_dir(cfg, case, method, k)
    stamp = run_fingerprint(cfg, case, method, k)  # checks its inputs' digests: a corrupt one stops the stage here
    if not force and (summary := finished_run(cfg, run, stamp, run_dir)) is not None:
        return summary
    artifacts.seed_everything(artifacts.derive_seed(cfg.seed, k))  # network init identical for a seed across reruns
    models = run_models(cfg, case, method, k)
    clear_finished(run_dir)  # forced or stale: only now that every input has loaded
    artifacts.save_config(cfg, run_dir)
    agent, fields = make_agent(cfg, method, models)
    if METHODS[method].weights in weights.CRITIC_RULES:  # the rule reads the agent's critic
        models["rule"].attach(agent.critic, lambda obs: prior_stats(models, obs)[0])
    buffer = sac.ReplayBuffer(cfg.rl.buffer_size, fields)
    env = domains.get(cfg.domain).make_env(case, cfg.env)
    state = resume(run_dir / layout.CHECKPOINT, stamp, agent, buffer, models.get("rule"), run_name(run))
    t0 = time.perf_counter() - state["wall_time"]
    finished = train_episodes(cfg, run, env, (agent, buffer, models), state, (stamp, run_dir, t0), stop_after)
    env.close()
    if not finished:
        return None
    summary = artifacts.finish_run(run_dir, stamp, run, pd.DataFrame(state["progress"]), state["evals"],
                                   time.perf_counter() - t0, updates=state["updates"])
    store_run(cfg, run_dir, run, stamp, summary["wall_time_s"])
    return summary


def finished_run(cfg, run, stamp, run_dir):
    """The summary of a run that needs no training: in the run store with today's fingerprint (its tables are
    copied into run_dir), or complete and up to date in run_dir (stored now if it was not). Else None."""
    if (summary := from_store(cfg, run, stamp, run_dir)) is not None:
        return summary
    summary_path = run_dir / "summary.json"
    if not (summary_path.exists() and artifacts.is_up_to_date(run_dir, stamp)):
        return None
    summary = json.loads(summary_path.read_text())
    if stored_run(cfg, run, stamp) is None:  # finished before it could be stored
        store_run(cfg, run_dir, run, stamp, summary["wall_time_s"], backfilled=True)
    print(f"[{run_name(run)}] complete and up to date; skipped (--force to rerun)")
    return summary


def run_models(cfg, case, method, k):
    """The frozen models the run acts with, its weight rule (the evaluation episodes run the same rule, frozen:
    weights.frozen), and the oracle weights behind the w_oracle_agreement diagnostic where it has them."""
    models, domain = load_method(cfg, case, method), domains.get(cfg.domain)
    if METHODS[method].learner == "skill":
        models["rule"] = weight_rule(cfg, case, method, len(models["priors"]), models.get("discriminator"),
                                     seed=artifacts.derive_seed(cfg.seed, k, "weight_net"))
    if oracle_diagnostic(domain, method):  # G7's diagnostic only (None if the case has no oracle weights)
        missing = [str(p) for p in diagnostic_inputs(cfg, case, method) if not Path(p).exists()]
        if missing:
            print(f"[{case}/{method}/seed{k}] w_oracle_agreement is logged as missing: its oracle table "
                  f"{', '.join(missing)} is absent (made by 03b_check_gates.py, make gates); the run acts the same")
        models["oracle_diagnostic"] = None if missing else domain.oracle_weights(cfg, case)
    return models


def clear_finished(run_dir):
    """A finished run that is retrained starts afresh: its summary first, so make never sees a stale target."""
    if (run_dir / "summary.json").exists():
        (run_dir / "summary.json").unlink()
        artifacts.remove_checked(run_dir / layout.CHECKPOINT)


def resume(ckpt_path, stamp, agent, buffer, rule, name):
    """The run's state at its last checkpoint (an incomplete run, killed or stopped, continues where it left off),
    or a fresh state: without a checkpoint, with a corrupt one, or with one of other settings."""
    state = {"episode": 0, "env_steps": 0, "updates": 0, "progress": [], "evals": [], "wall_time": 0.0}
    if not ckpt_path.exists():
        return state
    try:
        ckpt = artifacts.load_torch_checked(ckpt_path)
    except artifacts.CorruptArtifact as e:  # never resume from a bad file: the run starts from scratch
        print(f"warning: [{name}] {e}; starting afresh from episode 0", flush=True)
        return state
    if ckpt["fingerprint"] != stamp:  # a checkpoint of other parameters cannot continue this run
        print(f"[{name}] checkpoint.pt was made with other settings; starting afresh")
        return state
    state = load_checkpoint(ckpt, agent, buffer, rule)
    print(f"[{name}] resuming from checkpoint at episode {state['episode']}")
    return state


def update_schedule(cfg, method, agent, buffer, models, state):
    """(the current episode's update logs, on_step): after each stored transition, once warm-up is over, the
    learner's updates (learners/sac.py: the SAC update in plain view) and, for ASPiRe, its weight module's step."""
    r, learner, rule = cfg.rl, METHODS[method].learner, models.get("rule")
    updates_per = r.skill_updates_per_step if learner == "skill" else r.flat_updates_per_step
    fresh_rule = rule if METHODS[method].weights in weights.FRESH_RULES else None
    rule_learns, episode_logs = hasattr(rule, "learn"), []  # ASPiRe's weight module learns after each update

    def on_step(n):
        if state["episode"] >= r.warmup_episodes:
            with torch.enable_grad():  # the episode itself runs under no_grad
                for _ in range(updates_per * n):
                    batch = replay_batch(buffer, r.batch_size, fresh_rule)
                    logs = agent.update(batch)
                    if rule_learns:  # its loss and lambda_t, logged beside the learner's
                        logs = {**logs, "weight_loss": rule.learn(batch),
                                "weight_lambda": torch.tensor(rule.penalty_scale())}
                    episode_logs.append(logs)
            state["updates"] += updates_per * n
    return episode_logs, on_step


def progress_row(cfg, run, env, agent, ep, state, episode_logs, rule_learns):
    """progress.csv's row of one training episode: its outcome, the weights' mean over its skills, alpha, the KL
    and the episode means of the updates' logs."""
    (case, method, _), learner = run, METHODS[run[1]].learner
    row = {"episode": state["episode"], "env_steps": state["env_steps"], "return": ep["return"],
           "success": int(ep["success"]), **{key: ep[key] for key in env.EPISODE_INFO}}
    for i, task in enumerate(cfg.cases[case]):  # mean weight of each prior task over the episode's skills
        row[f"w_{task}"] = float(ep["w"][i]) if METHODS[method].priors == "per_task" else math.nan
    if hasattr(domains.get(cfg.domain), "oracle_weights"):  # G7: the weights' mass on the oracle's prior
        row["w_oracle_agreement"] = ep.get("w_oracle_agreement", math.nan)
    row["alpha"], row["kl"] = float(agent.log_alpha.detach().exp()), ep["kl"]
    if METHODS[method].start == "weighted_prior":  # how far pi has moved from its start, pi*
        row["kl_weighted_prior"] = ep["kl_weighted_prior"]
    for key in LEARNER_LOGS[learner] + (RULE_LOGS if rule_learns else ()):
        row[key] = float(torch.stack([u[key] for u in episode_logs]).mean()) if episode_logs else math.nan
    return row


def train_episode(cfg, run, e, env, agent, buffer, models, on_step):
    """Training episode e: its start depends on (seed, episode) only; flat SAC acts at random during warm-up."""
    r, (_, method, k) = cfg.rl, run
    reset_seed = artifacts.derive_seed(cfg.seed, k, e)
    if METHODS[method].learner == "skill":
        return skill_episode(env, agent, models, reset_seed, buffer, on_step=on_step,
                             time_limit_done=r.skill_time_limit_done)
    return flat_episode(env, agent, reset_seed, buffer, on_step=on_step,
                        random_actions=(method == "sac" and e < r.warmup_episodes))


def train_episodes(cfg, run, env, learner, state, where, stop_after):
    """The training loop, one episode at a time from state["episode"]: its progress row, the evaluation and the
    checkpoint at their periods (checkpoints at episode boundaries only). False if stopped after stop_after."""
    (agent, buffer, models), (stamp, run_dir, t0), r = learner, where, cfg.rl
    episode_logs, on_step = update_schedule(cfg, run[1], agent, buffer, models, state)
    steps0, t_start = state["env_steps"], time.perf_counter()
    bar = tqdm(total=r.episodes, initial=state["episode"], desc=run_name(run), unit="ep", dynamic_ncols=True,
               file=sys.stdout)
    while state["episode"] < r.episodes:
        episode_logs.clear()
        ep = train_episode(cfg, run, state["episode"], env, agent, buffer, models, on_step)
        state["env_steps"] += ep["steps"]
        state["progress"].append(progress_row(cfg, run, env, agent, ep, state, episode_logs,
                                              hasattr(models.get("rule"), "learn")))
        state["episode"] += 1
        if state["episode"] % r.eval_period == 0 or state["episode"] == r.episodes:
            sr, ret = evaluate(cfg, env, agent, run[1], models)
            state["evals"].append({"episode": state["episode"] - 1, "env_steps": state["env_steps"],
                                   "eval_success_rate": sr, "eval_return": ret})
        if state["episode"] % r.checkpoint_period == 0 or state["episode"] == r.episodes:
            state["wall_time"] = time.perf_counter() - t0
            save_checkpoint(run_dir / layout.CHECKPOINT, agent, buffer, models.get("rule"), state, stamp)
            write_tables(run_dir, state["progress"], state["evals"])
        steps_per_s = (state["env_steps"] - steps0) / max(time.perf_counter() - t_start, 1e-9)
        bar.update(1)
        bar.set_postfix(success=f"{np.mean([p['success'] for p in state['progress'][-20:]]):.2f}",
                        steps_s=f"{steps_per_s:.0f}")
        if stop_after is not None and stop_after <= state["episode"] < r.episodes:
            bar.close()
            print(f"[{run_name(run)}] stopped after {state['episode']} episodes (--stop-after-episodes)")
            return False
    bar.close()
    return True


# ---- the run store (mprrl/infra/run_store.py): finished runs' tables and provenance, committed with the results ----
def run_name(run):
    case, method, k = run
    return f"{case}/{method}/seed{k}"


def store_run(cfg, run_dir, run, stamp, wall_time_s, backfilled=False):
    run_store.store_run(cfg, run_dir, run, stamp, settings_fingerprint(cfg, *run), input_digests(cfg, *run[:2]),
                        wall_time_s, backfilled=backfilled)


def stored_run(cfg, run, stamp):
    """(folder, provenance) of the run in the store if it was made with this fingerprint, else None (a corrupt
    stored copy: a warning, and the run is made and stored again)."""
    try:
        found = run_store.stored(cfg, *run)
    except run_store.CorruptStoredRun as e:
        print(f"warning: [{run_name(run)}] {e}; the run is redone", flush=True)
        return None
    return found if found is not None and found[1]["fingerprint"] == stamp else None


def from_store(cfg, run, stamp, run_dir):
    """A run the store holds with today's fingerprint that run_dir does not hold complete: its tables are
    copied into run_dir (summary.json last: the Makefile's target) and its summary returned; else None. A
    checkpoint.pt there is another or an unfinished run's: it goes, once the stored files have been read."""
    if (run_dir / "summary.json").exists() and artifacts.is_up_to_date(run_dir, stamp):
        return None  # complete here as well: train_run's own skip
    found = stored_run(cfg, run, stamp)
    if found is None:
        return None
    data = run_store.read_files(*found)
    (run_dir / "summary.json").unlink(missing_ok=True)
    artifacts.remove_checked(run_dir / layout.CHECKPOINT)
    run_store.restore(data, run_dir, stamp)
    print(f"[{run_name(run)}] in the run store with today's fingerprint ({found[0]}); its tables "
          f"copied to {run_dir}, skipped (--force to rerun)")
    return json.loads(data["summary.json"])


def is_done(cfg, case, method, k):
    """train_run would skip the run: complete in artifacts_dir or in the run store with today's fingerprint."""
    stamp, run_dir = run_fingerprint(cfg, case, method, k), layout.run_dir(cfg, case, method, k)
    return ((run_dir / "summary.json").exists() and artifacts.is_up_to_date(run_dir, stamp)) or \
        stored_run(cfg, (case, method, k), stamp) is not None


def run_all(cfg, runs, args):
    """The selected runs one after another in this process; with several, the overall bar above each run's
    own: "run k of N", drawn as a line when a run starts (a live second bar would glue to the runs' printed
    lines, and `make -j2` draws two of these processes on one terminal)."""
    t0 = time.perf_counter()
    for i, (case, method, k) in enumerate(runs):
        if len(runs) > 1:
            print(tqdm.format_meter(i, len(runs), time.perf_counter() - t0, ncols=100, prefix=f"run {i + 1} of "
                                    f"{len(runs)}", bar_format="{desc} |{bar}| {elapsed}<{remaining}"), flush=True)
        train_run(cfg, case, method, k, force=args.force, stop_after=args.stop_after_episodes)


def main():
    args = parser.parse_args()
    if args.list_runs:  # for the Makefile: the run list only, no config printout
        try:
            cfg = config.load(args.profile, args.overrides, args.params)
        except config.ConfigError as e:
            print(f"config error: {e}", file=sys.stderr)
            sys.exit(2)
        for case, method, k in select_runs(cfg, args):
            print(f"{case}/{method}/seed{k}")
        return
    args, cfg = config.from_cli(parser)
    if args.address and args.launcher != "ray":
        parser.error("--address is for --launcher ray")
    torch.set_num_threads(cfg.torch_threads)
    sac.set_matmul_precision(cfg.rl.matmul_precision)
    runs = select_runs(cfg, args)
    for path in dict.fromkeys(p for case, method, _ in runs for p in method_inputs(cfg, case, method)):
        artifacts.require(path)  # every run's inputs before any run writes (a failing stage writes nothing)
    if args.launcher == "ray":
        from mprrl.tools import cluster  # Ray is optional: imported only on this path
        sys.exit(cluster.run_grid(cfg, runs, args))
    run_all(cfg, runs, args)


if __name__ == "__main__":
    main()
