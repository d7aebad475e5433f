"""Configuration: `params.yaml` + a profile + command-line overrides, validated before any work.

Resolution order (later wins):
  1. the top level of params.yaml (the default profile),
  2. `profiles.<name>` of params.yaml, merged key by key (`--profile smoke`),
  3. dotted overrides from the command line: `demos.per_task=5 seed=7 artifacts_dir=/tmp/a`.
An artifacts_dir set later than results_dir takes the results with it (<artifacts_dir>/results), so a scratch
run never writes into the committed results/.

Every key must be declared in SCHEMA below with its type and range; an unknown key, a wrong type
or an out-of-range value raises ConfigError naming the key, and so does a domain's check across keys (its
schema's check(cfg): the maze's geometry). Stage scripts turn that into a one-line
message and exit code 2 before anything is written (`from_cli`).
"""
import argparse
import math
import sys
from pathlib import Path

import yaml

from infra import numerics

from domains import DOMAINS, domain_check, domain_has_oracle_weights, domain_schema, domain_tasks

ROOT = Path(__file__).resolve().parent.parent
PARAMS_PATH = ROOT / "params.yaml"


class ConfigError(ValueError):
    pass


class Config(dict):
    """A nested dict that also reads as attributes: cfg.demos.per_task == cfg["demos"]["per_task"]."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def to_dict(self):
        return {k: v.to_dict() if isinstance(v, Config) else v for k, v in self.items()}


# ----------------------------------------------------------------------------------------------
# Validators: each takes (key, value) and returns the value (possibly coerced) or raises.
# ----------------------------------------------------------------------------------------------
def _fail(key, value, what):
    raise ConfigError(f"{key}: {what}, got {value!r}")


def Int(lo=-math.inf, hi=math.inf):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            _fail(key, v, "expected an integer")
        if not lo <= v <= hi:
            _fail(key, v, f"must be in [{lo}, {hi}]")
        return v
    return check


def Float(lo=-math.inf, hi=math.inf):
    def check(key, v):
        if isinstance(v, str):  # PyYAML reads 1e-3 (no dot) as a string; accept it as a number
            try:
                v = float(v)
            except ValueError:
                _fail(key, v, "expected a number")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            _fail(key, v, "expected a finite number")
        if not lo <= v <= hi:
            _fail(key, v, f"must be in [{lo}, {hi}]")
        return float(v)
    return check


def Bool():
    def check(key, v):
        if not isinstance(v, bool):
            _fail(key, v, "expected true or false")
        return v
    return check


def Str():
    def check(key, v):
        if not isinstance(v, str) or not v:
            _fail(key, v, "expected a non-empty string")
        return v
    return check


def Choice(*options):
    def check(key, v):
        if v not in options:
            _fail(key, v, f"must be one of {list(options)}")
        return v
    return check


def List(item, min_len=0, max_len=math.inf, unique=False):
    """A list whose items pass `item` (another validator)."""
    def check(key, v):
        if not isinstance(v, list) or not min_len <= len(v) <= max_len:
            _fail(key, v, f"expected a list of {min_len}..{max_len} items")
        out = [item(f"{key}[{i}]", x) for i, x in enumerate(v)]
        if unique and len(set(map(str, out))) != len(out):
            _fail(key, v, "items must be unique")
        return out
    return check


def OrNone(item):
    """null (YAML ~ or null) or a value that passes `item`."""
    def check(key, v):
        return None if v is None else item(key, v)
    return check


def Range(lo, hi):
    """A [low, high] pair of numbers inside [lo, hi] with low <= high."""
    def check(key, v):
        v = List(Float(lo, hi), 2, 2)(key, v)
        if v[0] > v[1]:
            _fail(key, v, "expected [low, high] with low <= high")
        return v
    return check


def Cases(tasks=None, may_be_empty=False):
    """cases: {target task: [prior tasks]} among the domain's tasks (None: any names, checked later
    against the tasks the resolved config defines); the target is never its own prior."""
    def check(key, v):
        if not isinstance(v, dict) or (not v and not may_be_empty):
            _fail(key, v, "expected a mapping target -> list of prior tasks")
        for target, priors in v.items():
            task = Choice(*tasks) if tasks else Str()
            task(f"{key}.{target}", target)
            List(task, 1, len(tasks) - 1 if tasks else math.inf, unique=True)(f"{key}.{target}", priors)
            if target in priors:
                _fail(f"{key}.{target}", priors, "the target task cannot be one of its priors")
        return v
    return check


# ----------------------------------------------------------------------------------------------
# SCHEMA: every key of params.yaml, dotted. Values live in params.yaml only.
# ----------------------------------------------------------------------------------------------
# Shared by every domain. Each domain adds its own keys (domains/<name>/schema.py: its env, demos, ...)
# and sets, in its section of params.yaml, the keys marked per domain below.
SCHEMA = {
    # --- top level ---
    "domain": Choice(*DOMAINS),
    "seed": Int(0, 2**31 - 1),
    "torch_threads": Int(1, 64),
}
PER_DOMAIN = {  # and `cases`, `card_cases`, checked against the domain's tasks
    "artifacts_dir": Str(),                   # where every stage writes (one folder per stage)
    "results_dir": Str(),                     # where stages 03b, 05 write (follows a later artifacts_dir: below)
    "demos.per_task": Int(1, 100000),         # stage 01: successful demos kept per task
    "demos.max_attempts": Int(1, 1000000),    # expert episodes per task before stage 01 gives up
    "demos.probe_episodes": Int(1, 100000),   # episodes per task of the shared probe policy
    # stage 03b, the gates before any RL run (a gate reports; it never stops a stage)
    "gates.episodes": Int(1, 100000),             # fixed episodes per prior source (the eval seeds and more)
    "gates.expert_min": Float(0.0, 1.0),          # the scripted expert's success on every task
    "gates.own_prior_min": Float(0.0, 1.0),       # each task's own prior alone on its own task
    "gates.non_target_max": OrNone(Float(0.0, 1.0)),        # each non-target prior alone on the target
    "gates.non_target_max_ratio": OrNone(Float(0.0, 10.0)), # the same, relative to the target's own prior
    "gates.discriminator_min": Float(0.0, 1.0),   # D's held-out accuracy on the in-side of the domain's split
}
# --- skills: stage 02 (02_train_vae_priors.py, learners/nets.py) ---
SKILLS_SCHEMA = {
    "prior_min_log_std": Float(-10.0, 1.0),
    "decoder": Choice("open_loop", "closed_loop"),
    "horizon": Int(1, 100),
    "latent_dim": Int(1, 64),
    "beta": Float(0.0, 10.0),
    "vae_hidden": List(Int(1, 4096), 1, 6),
    "prior_hidden": List(Int(1, 4096), 1, 6),
    "bc_hidden": List(Int(1, 4096), 1, 6),
    "vae_steps": Int(1, 10**7),
    "prior_steps": Int(1, 10**7),
    "bc_steps": Int(1, 10**7),
    "batch_size": Int(1, 65536),
    "lr": Float(1e-7, 1.0),
    "held_out_fraction": Float(0.01, 0.9),
    "bc_action_clip": Float(0.5, 1.0),
    "fit_min_channel_sum": Float(0.0, 1000.0),
    "model_restarts": Int(1, 100),
    "selection_episodes": Int(1, 100000),
}
# --- discriminator: stage 03 (03_train_discriminator.py) and task weights (learners/weights.py) ---
DISCRIMINATOR_SCHEMA = {
    "hidden": List(Int(1, 4096), 1, 6),
    "steps": Int(1, 10**7),
    "batch_size": Int(1, 65536),
    "lr": Float(1e-7, 1.0),
    "held_out_fraction": Float(0.01, 0.9),
}
# --- rl: stage 04 (04_train_mprrl.py, learners/sac.py) ---
# The methods: the one home of their names and of what each one is (stages 04 and 05, README).
#   learner   skill (SAC over skills z, regularised towards skill priors) | flat (SAC on the 8-d action)
#   priors    per_task (one per prior task, task weights) | pooled | oracle (the target's own) | none
#   weights   the weight rule (learners/weights.py RULES): adaptive | hardmax | uniform (the paper's), bayes |
#             oracle (privileged: the domain's oracle_weights) | evidence | learned (w(s), a net trained across
#             episodes: LEARNING_RULES) | critic | aspire (w(s) from the agent's critic: CRITIC_RULES); None for one
#             prior or flat
#   regularizer  weighted_kl (the paper's Gamma) | product_prior (KL to the weighted product of priors)
#   discriminator  demos (trained on the experts' demos) | dynamics (on one shared probe policy's transitions)
#   start     how pi(z|s) starts: prior_copy (a copy of one prior's network, rl.policy_init: the pooled prior for
#             mprrl and spirl, the own prior for the oracle; the paper's) | weighted_prior (the w-weighted product of
#             the priors at s plus a residual MLP whose last layer starts at zero, rl.residual_hidden: the _wps
#             methods, beyond the paper; docs/method.md) | None (flat)
def _skill(priors, weights=None, regularizer="weighted_kl", discriminator=None, what="", start="prior_copy"):
    return dict(learner="skill", priors=priors, weights=weights, regularizer=regularizer,
                discriminator=discriminator, what=what, start=start)


def _wps(base):
    """The method `base` with the weighted-prior start (beyond the paper): pi(z|s) = pi*(w(s), priors at s) + a
    residual MLP, so it follows the weights from the first episode, and the regulariser, KL(pi || pi*), acts on the
    residual only. The product-prior form: the weighted KL's floor c(s) would enter the critic's value and pay the
    agent for states where the weights are sure (c = 0), a shut gate among them (docs/method.md, issue 28's fix)."""
    return {**METHODS[base], "start": "weighted_prior", "regularizer": "product_prior",
            "what": f"as {base}, the policy starts at the weighted prior (pi* of the weights and priors at s + a "
                    "residual MLP; regularised by KL(pi || pi*); beyond the paper)"}


METHODS = {
    "mprrl_adaptive": _skill("per_task", "adaptive", discriminator="demos",
                             what="MPR-RL (paper): weighted KL, softmax weights of the demo discriminator"),
    "mprrl_hardmax": _skill("per_task", "hardmax", discriminator="demos",
                            what="MPR-RL: weighted KL, one-hot argmax of the demo discriminator"),
    "mprrl_uniform": _skill("per_task", "uniform", what="MPR-RL: weighted KL, weights 1/m"),
    "mprrl_adaptive_pp": _skill("per_task", "adaptive", "product_prior", "demos",
                                what="as mprrl_adaptive, KL to the product prior (no floor c in critic, alpha)"),
    "mprrl_hardmax_pp": _skill("per_task", "hardmax", "product_prior", "demos",
                               what="as mprrl_hardmax with the product prior (one-hot: KL to one prior)"),
    "mprrl_uniform_pp": _skill("per_task", "uniform", "product_prior",
                               what="as mprrl_uniform with the product prior"),
    "mprrl_adaptive_dyn": _skill("per_task", "adaptive", discriminator="dynamics",
                                 what="as mprrl_adaptive, weights from the dynamics discriminator"),
    "mprrl_adaptive_dyn_pp": _skill("per_task", "adaptive", "product_prior", "dynamics",
                                    what="dynamics discriminator and product prior together"),
    "mprrl_bayes_w": _skill("per_task", "bayes", discriminator="dynamics",
                            what="beyond the paper: weighted KL, a Bayes filter over the dynamics discriminator's "
                                 "evidence, carried across the episode's skills (SPEC 12)"),
    "mprrl_oracle_w": _skill("per_task", "oracle",
                             what="privileged diagnostic beyond the paper: weighted KL, the domain's oracle weights "
                                  "(maze: G4's room rule; peg: the best prior per raw-yaw bin), pooled start as the other "
                                  "mprrl rows"),
    "mprrl_evidence_w": _skill("per_task", "evidence", discriminator="dynamics",
                               what="beyond the paper: weighted KL, w(s) = softmax g(s), a net regressing the dynamics "
                                    "discriminator's discounted evidence-to-go along the agent's own episodes (SPEC 12)"),
    "mprrl_learned_w": _skill("per_task", "learned", discriminator="dynamics",
                              what="beyond the paper: weighted KL, w(s) = softmax g(s) fitted to softmax of the dynamics "
                                   "discriminator's evidence over the next transitions (SPEC 12's local reference)"),
    "mprrl_critic_w": _skill("per_task", "critic",
                             what="beyond the paper: weighted KL, w(s) = softmax over priors of the critic's value of "
                                  "each prior's mean skill at s (in the spirit of CUP; SPEC 12)"),
    "aspire": _skill("per_task", "aspire",
                     what="peer (ASPiRe, Xu et al. 2022): weighted KL (its raw_kl form), w(s) its adaptive weight "
                          "module, trained on the critic's value of the composite prior; the kit's learner around it"),
    "spirl": _skill("pooled", what="SPiRL: one prior on the pooled prior-shape demos"),
    "spirl_oracle": _skill("oracle", what="SPiRL with the target shape's own skill model and prior"),
    "sac": dict(learner="flat", priors="none", weights=None, regularizer=None, discriminator=None,
                what="flat SAC from scratch (published settings)", start=None),
    "bc_sac": dict(learner="flat", priors="none", weights=None, regularizer=None, discriminator=None,
                   what="flat SAC whose actor starts from BC on the pooled prior-shape demos", start=None),
}
# The weighted-prior start (beyond the paper): a _wps row is its base row with start="weighted_prior".
METHODS["mprrl_uniform_wps"] = _wps("mprrl_uniform")
METHODS["mprrl_adaptive_wps"] = _wps("mprrl_adaptive")
METHODS["mprrl_oracle_w_wps"] = _wps("mprrl_oracle_w")  # gate G6: the learner with the right weights (privileged)
METHODS["mprrl_evidence_w_wps"] = _wps("mprrl_evidence_w")  # gate G7's candidate: non-privileged weights of s
for _base in ("mprrl_bayes_w", "mprrl_learned_w", "mprrl_critic_w", "aspire"):
    METHODS[f"{_base}_wps"] = _wps(_base)
RL_METHODS = tuple(METHODS)


def alpha_bound(rl, method):
    """The bound on a skill-space method's alpha: rl.max_alpha for every one, and rl.multi_prior_max_alpha as
    well for the methods with one prior per task: the pooled-start pi(z|s) does not see the weights, so where the
    priors that the weights pick disagree, no policy holds the divergence at delta and alpha grows for ever
    (results/peg/README.md); the _wps rows, whose pi reads the weights, keep the same bound (as measured in G6)."""
    bounds = [rl.max_alpha]
    if METHODS[method]["priors"] == "per_task":
        bounds.append(rl.multi_prior_max_alpha)
    return min([math.inf] + [b for b in bounds if b is not None])


METHOD_LIST = List(Choice(*RL_METHODS), 1, len(RL_METHODS), unique=True)  # rl.methods, plots.improvement_references
RL_SCHEMA = {
    "seeds": Int(1, 100),
    "episodes": Int(1, 10**6),
    "methods": METHOD_LIST,
    "gamma": Float(0.0, 1.0),
    "tau": Float(0.0, 1.0),
    "critic_lr": Float(1e-7, 1.0),
    "actor_lr": Float(1e-7, 1.0),
    "alpha_lr": Float(1e-7, 1.0),
    "skill_alpha_lr": Float(1e-7, 1.0),
    "batch_size": Int(1, 65536),
    "buffer_size": Int(1, 10**8),
    "critic_hidden": List(Int(1, 4096), 1, 8),
    "actor_hidden": List(Int(1, 4096), 1, 8),
    "policy_init": Choice("prior", "random"),
    "residual_hidden": List(Int(1, 4096), 1, 8),
    "init_alpha": Float(1e-8, 1e4),
    "target_divergence": Float(0.0, 1e4),
    "max_alpha": OrNone(Float(1e-8, 1e8)),
    "multi_prior_max_alpha": OrNone(Float(1e-8, 1e8)),
    "alpha_target": Choice("divergence", "above_floor"),
    "bayes_decay": Float(0.0, 1.0),
    "bayes_floor": Float(1e-6, 1.0),
    "weight_net_hidden": List(Int(1, 4096), 1, 8),
    "weight_net_lr": Float(1e-7, 1.0),
    "weight_net_steps": Int(0, 1000),
    "weight_net_batch_size": Int(1, 65536),
    "evidence_llr_floor": Float(1e-6, 1.0),
    "evidence_discount": Float(0.0, 1.0),
    "critic_w_temperature": Float(1e-6, 1e6),
    "aspire_hidden": List(Int(1, 4096), 1, 16),
    "aspire_lr": Float(1e-7, 1.0),
    "aspire_temperature": Float(1e-6, 1e6),
    "aspire_samples": Int(1, 10000),
    "aspire_lambda": Float(0.0, 1e6),
    "aspire_lambda_min": Float(0.0, 1.0),
    "aspire_anneal_updates": Int(1, 10**9),
    "local_evidence_window": Int(1, 10000),
    "skill_time_limit_done": Bool(),
    "policy_min_log_std": Float(-20.0, 1.0),
    "target_entropy": Float(-1e3, 1e3),
    "warmup_episodes": Int(0, 10**6),
    "skill_updates_per_step": Int(0, 1000),
    "flat_updates_per_step": Int(0, 1000),
    "eval_period": Int(1, 10**6),
    "eval_episodes": Int(1, 1000),
    "checkpoint_period": Int(1, 10**6),
    "matmul_precision": Choice("fp32", "bf16"),
}
# --- plots: stage 05 (05_eval_plots.py) ---
PLOTS_SCHEMA = {
    "smooth_episodes": Int(1, 10_000),
    "final_episodes": Int(1, 10_000),
    "success_threshold": Float(0.0, 1.0),
    "prior_rollout_episodes": Int(1, 100000),
    "dpi": Int(50, 600),
    "video_every": Int(1, 1000),
    "video_width": Int(32, 1280),
    "bootstrap_reps": Int(10, 10**6),
    "improvement_references": METHOD_LIST,
}
for _section, _schema in [("skills", SKILLS_SCHEMA),
                          ("discriminator", DISCRIMINATOR_SCHEMA), ("rl", RL_SCHEMA),
                          ("plots", PLOTS_SCHEMA)]:
    SCHEMA.update({f"{_section}.{k}": v for k, v in _schema.items()})
# Keys whose value is itself a mapping checked as a whole (not descended into).
_LEAF_MAPPINGS = {"cases", "card_cases", "env.layouts"}  # the maze's layouts are data too


# ----------------------------------------------------------------------------------------------
# Loading, merging, validating
# ----------------------------------------------------------------------------------------------
def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in _LEAF_MAPPINGS:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _unflatten(flat):
    root = Config()
    for key, v in flat.items():
        node = root
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, Config())
        node[leaf] = v
    return root


def _check_keys(flat, schema, where):
    for key in flat:
        if key not in schema:
            section = key.split(".")[0]
            near = sorted(k for k in schema if k.startswith(section + "."))[:8]
            hint = f" (known keys in '{section}': {', '.join(near)}, ...)" if near else ""
            raise ConfigError(f"{where}: unknown key '{key}'{hint}")


def schema_for(domain):
    """Every key of a config of `domain`: the shared ones, the per-domain ones and the domain's own."""
    cases = {"cases": Cases(), "card_cases": Cases(may_be_empty=True)}
    return {**SCHEMA, **PER_DOMAIN, **cases, **domain_schema(domain)}


def _split_domains(raw, where):
    """(the shared part, {domain: its section}) of params.yaml's top level or of a profile."""
    raw = dict(raw or {})
    sections = {d: raw.pop(d) or {} for d in DOMAINS if d in raw}
    for d, section in sections.items():
        if not isinstance(section, dict):
            raise ConfigError(f"{where}: section '{d}' must be a mapping, got {section!r}")
    return raw, sections


def parse_override(text):
    """'demos.per_task=5' -> ('demos.per_task', 5); values are read as YAML scalars/lists."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' is not of the form key=value")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw != "" else ""
    except yaml.YAMLError as e:
        raise ConfigError(f"override '{text}': cannot read value ({e})") from None
    return key.strip(), value


def load(profile="default", overrides=(), params_path=PARAMS_PATH):
    """Resolve params.yaml + profile + overrides ('key=value' strings or a dict) into a Config.

    The domain (`domain`: an override wins over the profile, the profile over params.yaml) picks which
    section of params.yaml (`peg:`, `maze:`) is merged over the shared keys, in params.yaml and in the
    profile alike. An override `<domain>.key=value` applies only when that domain runs, so one command
    line can serve both (`make all ARGS="maze.rl.seeds=5"`)."""
    params_path = Path(params_path)
    try:
        raw = yaml.safe_load(params_path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"parameter file not found: {params_path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{params_path}: not valid YAML ({e})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{params_path}: expected a mapping at the top level")
    profiles = raw.pop("profiles", {}) or {}
    shared, sections = _split_domains(raw, params_path.name)
    if profile != "default" and profile not in profiles:
        raise ConfigError(f"unknown profile '{profile}' (params.yaml has: default, {', '.join(profiles)})")
    prof_shared, prof_sections = _split_domains(profiles.get(profile), f"profile '{profile}'")
    if isinstance(overrides, dict):
        items = list(_flatten(overrides).items())
    else:
        items = [parse_override(o) for o in overrides]
    domain = next((v for k, v in reversed(items) if k == "domain"), prof_shared.get("domain", shared.get("domain")))
    Choice(*DOMAINS)("domain", domain)
    schema = schema_for(domain)

    flat = _flatten(shared) | _flatten(sections.get(domain, {}))
    _check_keys(flat, schema, f"{params_path.name} (domain {domain})")
    missing = sorted(set(schema) - set(flat))
    if missing:
        raise ConfigError(f"{params_path.name}: missing keys {missing} (domain {domain})")
    prof = _flatten(prof_shared) | _flatten(prof_sections.get(domain, {}))
    _check_keys(prof, schema, f"profile '{profile}' (domain {domain})")
    flat.update(prof)
    set_at = {key: "profile" for key in prof}  # where each key was last set (for results_dir's rule)
    for key, value in items:
        head, _, rest = key.partition(".")
        if head in DOMAINS and rest:  # <domain>.key=value: only for that domain
            if head != domain:
                continue
            key = rest
        leaf = next((m for m in _LEAF_MAPPINGS if key.startswith(m + ".")), None)
        if leaf:  # one entry of a mapping, e.g. cases.hexagon=[circle, square]
            flat[leaf] = {**flat[leaf], key[len(leaf) + 1:]: value}
            continue
        _check_keys({key: value}, schema, "override")
        flat[key], set_at[key] = value, "command line"
    _results_follow_artifacts(flat, set_at)
    flat = {key: schema[key](key, v) for key, v in flat.items()}
    cfg = _unflatten(flat)
    Cases(domain_tasks(cfg))("cases", cfg.cases)  # the tasks may be data of the config (the maze's layouts)
    Cases(domain_tasks(cfg), may_be_empty=True)("card_cases", cfg.card_cases)
    if set(cfg.cases) & set(cfg.card_cases):
        raise ConfigError(f"card_cases: {sorted(set(cfg.cases) & set(cfg.card_cases))} already a case (the card "
                          "reads every case; card_cases adds targets that have no RL grid)")
    domain_check(cfg)  # the domain's constraints across keys (the maze's geometry)
    privileged = [m for m in cfg.rl.methods if METHODS[m]["weights"] == "oracle"]
    if privileged and not domain_has_oracle_weights(cfg.domain):
        raise ConfigError(f"rl.methods: {', '.join(privileged)} need privileged oracle weights, which domain "
                          f"{cfg.domain!r} does not define (domains/{cfg.domain}/domain.py oracle_weights); leave "
                          "them out of rl.methods there")
    cfg["profile"] = profile
    return cfg


def _results_follow_artifacts(flat, set_at):
    """A scratch run never writes into the committed results: where artifacts_dir is set later than results_dir
    (a profile over params.yaml, the command line over both), results_dir becomes <artifacts_dir>/results."""
    rank = {None: 0, "profile": 1, "command line": 2}
    if rank[set_at.get("artifacts_dir")] > rank[set_at.get("results_dir")]:
        flat["results_dir"] = str(Path(str(flat["artifacts_dir"])) / "results")


def model_cases(cfg):
    """{target: its prior tasks} of every target that gets a skill model and an oracle: the grid's `cases`,
    then the family card's `card_cases` (no RL grid)."""
    return {**cfg.cases, **cfg.card_cases}


def grid_runs(cfg, cases=None, methods=None, seeds=None):
    """The RL runs [(case, method, k)]: every case x method x seed index, by default the grid's (`cases`,
    rl.methods, 0..rl.seeds-1). Stage 04 runs them; the Makefile names one target per run from this list."""
    cases = list(cfg.cases) if cases is None else cases
    methods = list(cfg.rl.methods) if methods is None else methods
    seeds = range(cfg.rl.seeds) if seeds is None else seeds
    return [(c, m, k) for c in cases for m in methods for k in seeds]


def profile_domains(profile="default", params_path=PARAMS_PATH):
    """The domains a profile runs: the one it names (`domain:`, e.g. v1 is the peg's), else every domain."""
    profiles = (yaml.safe_load(Path(params_path).read_text()) or {}).get("profiles") or {}
    named = (profiles.get(profile) or {}).get("domain")
    return [named] if named else list(DOMAINS)


def dump(cfg):
    """The resolved config as YAML text (what stages print and save beside their artifacts)."""
    return yaml.safe_dump(cfg.to_dict() if isinstance(cfg, Config) else cfg, sort_keys=False)


# ----------------------------------------------------------------------------------------------
# Command line, shared by every stage
# ----------------------------------------------------------------------------------------------
def make_parser(doc):
    """An argparse parser with --profile, --params and positional dotted overrides."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="dotted overrides of params.yaml, e.g. demos.per_task=5 seed=7")
    parser.add_argument("--profile", default="default",
                        help="a profile of params.yaml merged over the defaults (e.g. smoke)")
    parser.add_argument("--params", default=str(PARAMS_PATH), help="the parameter file")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="print the whole resolved config (else one line names the config.yaml it is saved to)")
    # Overrides may stand anywhere among the options, in several groups: plain parse_args takes one
    # contiguous group only ("unrecognized arguments"), so every caller gets the intermixed parse.
    parser.parse_args = parser.parse_intermixed_args
    return parser


def from_cli(parser, argv=None):
    """Parse the command line and resolve the config; on a bad value print it and exit 2. With -v print
    the whole config; a stage names the config.yaml it saves it to either way (artifacts.save_config)."""
    try:
        numerics.check()  # every stage: numpy and torch loaded under the pinned CPU numerics
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    args = parser.parse_args(argv)
    try:
        cfg = load(args.profile, args.overrides, args.params)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    if args.verbose:
        print(f"# resolved config (profile: {args.profile})")
        print(dump(cfg), end="", flush=True)
    return args, cfg
