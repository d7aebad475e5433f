"""The kit's configuration: params.yaml's shared keys, the methods' and every domain's, validated before any work.

Resolution order (later wins):
  1. the top level of params.yaml (the default profile),
  2. `profiles.<name>` of params.yaml, merged key by key (`--profile smoke`),
  3. dotted overrides from the command line: `demos.per_task=5 seed=7 artifacts_dir=/tmp/a`.
An artifacts_dir set later than results_dir takes the results with it (<artifacts_dir>/results), so a scratch
run never writes into the committed results/.

Every key is declared below (shared) or in its domain's schema.py with its type and range; the machinery that
reads and checks them is mprrl/infra/config.py. This module imports nothing heavy: a stage resolves its config
before it imports torch or a simulator, so a bad override fails in about a second.
"""
import sys

from mprrl import domains
from mprrl.infra.config import (PARAMS_PATH, ROOT, Bool, Cases, Choice, Config, ConfigError, Float,  # noqa: F401
                                Int, List, OrNone, Schema, Str, dump, make_parser, parse_override)
from mprrl.infra import config as _machinery
from mprrl.methods import METHODS, RL_METHODS

# ----------------------------------------------------------------------------------------------
# SCHEMA: every shared key of params.yaml, dotted. Values live in params.yaml only.
# ----------------------------------------------------------------------------------------------
# Shared by every domain. Each domain adds its own keys (mprrl/domains/<name>/schema.py: its env, demos, ...)
# and sets, in its section of params.yaml, the keys marked per domain below.
SCHEMA = {
    # --- top level ---
    "domain": Choice(*domains.DOMAINS),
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
# --- skills: stage 02 (02_train_vae_priors.py, mprrl/learners/nets.py) ---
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
# --- discriminator: stage 03 (03_train_discriminator.py) and task weights (mprrl/learners/weights.py) ---
DISCRIMINATOR_SCHEMA = {
    "hidden": List(Int(1, 4096), 1, 6),
    "steps": Int(1, 10**7),
    "batch_size": Int(1, 65536),
    "lr": Float(1e-7, 1.0),
    "held_out_fraction": Float(0.01, 0.9),
}
# --- rl: stage 04 (04_train_mprrl.py, mprrl/learners/sac.py); the methods are mprrl/methods.py's ---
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
# Keys whose value is itself a mapping checked as a whole (not descended into); a domain adds its own
# (schema.LEAF_MAPPINGS: the maze's layouts are data too).
LEAF_MAPPINGS = frozenset({"cases", "card_cases"}).union(*domains.leaf_mappings())


# ----------------------------------------------------------------------------------------------
# Resolving
# ----------------------------------------------------------------------------------------------
def keys_of(domain):
    """Every key of a config of `domain`: the shared ones, the per-domain ones and the domain's own."""
    cases = {"cases": Cases(), "card_cases": Cases(may_be_empty=True)}
    return {**SCHEMA, **PER_DOMAIN, **cases, **domains.schema(domain)}


def check(cfg):
    """The constraints across keys of a resolved config: the cases among the domain's tasks (which may be data of
    the config: the maze's layouts), the domain's own (the maze's geometry), privileged methods only where the
    domain has oracle weights."""
    tasks = domains.tasks(cfg)
    Cases(tasks)("cases", cfg.cases)
    Cases(tasks, may_be_empty=True)("card_cases", cfg.card_cases)
    if set(cfg.cases) & set(cfg.card_cases):
        raise ConfigError(f"card_cases: {sorted(set(cfg.cases) & set(cfg.card_cases))} already a case (the card "
                          "reads every case; card_cases adds targets that have no RL grid)")
    domains.check(cfg)
    privileged = [m for m in cfg.rl.methods if METHODS[m].weights == "oracle"]
    if privileged and not domains.has_oracle_weights(cfg.domain):
        raise ConfigError(f"rl.methods: {', '.join(privileged)} need privileged oracle weights, which domain "
                          f"{cfg.domain!r} does not define (mprrl/domains/{cfg.domain}/domain.py oracle_weights); "
                          "leave them out of rl.methods there")


KIT = Schema(domains=domains.DOMAINS, keys=keys_of, leaf_mappings=LEAF_MAPPINGS, check=check)


def load(profile="default", overrides=(), params_path=PARAMS_PATH):
    """Resolve params.yaml + profile + overrides ('key=value' strings or a dict) into a Config.

    The domain (`domain`: an override wins over the profile, the profile over params.yaml) picks which
    section of params.yaml (`peg:`, `maze:`) is merged over the shared keys, in params.yaml and in the
    profile alike. An override `<domain>.key=value` applies only when that domain runs, so one command
    line can serve both (`make all ARGS="maze.rl.seeds=5"`)."""
    return _machinery.load(KIT, profile, overrides, params_path)


def from_cli(parser, argv=None):
    """Parse a stage's command line and resolve its config; on a bad value print it and exit 2."""
    return _machinery.from_cli(KIT, parser, argv)


def check_cli(argv=None):
    """Resolve the config a stage's command line asks for (--profile, --params, its dotted overrides) and exit 2
    with the config error if it is bad. A stage calls it first, before torch and the simulators load, so a bad
    override fails in about a second; from_cli parses the whole command line later."""
    argv = list(sys.argv[1:] if argv is None else argv)
    options = {"--profile": "default", "--params": str(PARAMS_PATH)}
    for i, token in enumerate(argv):
        name, eq, value = token.partition("=")
        if name in options:
            options[name] = value if eq else (argv[i + 1] if i + 1 < len(argv) else options[name])
    overrides = [t for t in argv if "=" in t and not t.startswith("-") and t not in options.values()]
    try:
        load(options["--profile"], overrides, options["--params"])
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)


def profile_domains(profile="default", params_path=PARAMS_PATH):
    """The domains a profile runs: the one it names (`domain:`), else every domain, in params.yaml's order."""
    return _machinery.profile_domains(domains.DOMAINS, profile, params_path)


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
