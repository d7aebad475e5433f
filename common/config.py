"""Configuration: `params.yaml` + a profile + command-line overrides, validated before any work.

Resolution order (later wins):
  1. the top level of params.yaml (the default profile),
  2. `profiles.<name>` of params.yaml, merged key by key (`--profile smoke`),
  3. dotted overrides from the command line: `demos.per_shape=5 seed=7 artifacts_dir=/tmp/a`.

Every key must be declared in SCHEMA below with its type and range; an unknown key, a wrong type
or an out-of-range value raises ConfigError naming the key. Stage scripts turn that into a one-line
message and exit code 2 before anything is written (`from_cli`).
"""
import argparse
import math
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
PARAMS_PATH = ROOT / "params.yaml"
SHAPES = ("circle", "hexagon", "square", "triangle")


class ConfigError(ValueError):
    pass


class Config(dict):
    """A nested dict that also reads as attributes: cfg.demos.per_shape == cfg["demos"]["per_shape"]."""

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


def Cases():
    """cases: {target_shape: [prior shapes]}: the target is never one of its own priors."""
    def check(key, v):
        if not isinstance(v, dict) or not v:
            _fail(key, v, "expected a mapping target -> list of prior shapes")
        for target, priors in v.items():
            Choice(*SHAPES)(f"{key}.{target}", target)
            List(Choice(*SHAPES), 1, 3, unique=True)(f"{key}.{target}", priors)
            if target in priors:
                _fail(f"{key}.{target}", priors, "the target shape cannot be one of its priors")
        return v
    return check


# ----------------------------------------------------------------------------------------------
# SCHEMA: every key of params.yaml, dotted. Values live in params.yaml only.
# ----------------------------------------------------------------------------------------------
SCHEMA = {
    # --- top level ---
    "seed": Int(0, 2**31 - 1),
    "artifacts_dir": Str(),
    "results_dir": Str(),
    "torch_threads": Int(1, 64),
    "cases": Cases(),
}
# --- env: simulation, controller, shapes, task (common/sim.py, common/shapes.py, common/env.py) ---
ENV_SCHEMA = {
    "physics_hz": Int(60, 2000),
    "action_repeat": Int(1, 100),
    "solver_iterations": Int(1, 1000),
    "episode_steps": Int(1, 10000),
    "max_step_xyz": Float(1e-5, 0.05),
    "max_step_yaw": Float(1e-5, 0.5),
    "stiffness_trans": Range(10.0, 5000.0),
    "stiffness_yaw": Range(0.5, 200.0),
    "stiffness_rot_xy": Float(0.5, 500.0),
    "stiffness_null": Float(0.0, 500.0),
    "damping_ratio": Float(0.05, 2.0),
    "friction": Float(0.0, 2.0),
    "workspace_xy": Float(0.001, 0.2),
    "workspace_z": Range(-0.2, 0.5),
    "workspace_yaw": Float(0.0, 2.5),
    "peg_size": Float(0.005, 0.08),
    "peg_length": Float(0.03, 0.3),
    "peg_protrusion": Float(0.0, 0.2),
    "clearance": Float(0.0001, 0.01),
    "hole_depth": Float(0.005, 0.15),
    "hole_wall": Float(0.005, 0.2),
    "hole_floor": Float(0.002, 0.1),
    "circle_sides": Int(8, 128),
    "hole_x": Float(0.2, 0.8),
    "hole_y": Float(-0.5, 0.5),
    "hole_top_z": Float(0.0, 0.6),
    "success_depth": Float(0.001, 0.15),
    "init_height": Float(0.0, 0.2),
    "init_xy_radius": Float(0.0, 0.1),
    "init_yaw_range": Float(0.0, 1.5),
    "hole_estimate_error": Float(0.0, 0.05),
    "reward_dist_scale": Float(0.0, 1000.0),
    "success_bonus": Float(0.0, 1000.0),
}
# --- demos: scripted expert and stage 01 (common/expert.py, 01_collect_demos.py) ---
DEMOS_SCHEMA = {
    "per_shape": Int(1, 100000),
    "max_attempts": Int(1, 1000000),
    "action_noise": Float(0.0, 2.0),
    "stiffness_noise": Float(0.0, 2.0),
    "estimate_error": Float(0.0, 0.05),
    "probe_episodes": Int(1, 100000),
    "approach_height": Float(0.0, 0.1),
    "xy_tolerance": Float(1e-5, 0.05),
    "yaw_tolerance": Float(1e-4, 1.0),
    "descend_force": Float(0.0, 100.0),
    "stuck_depth": Float(0.0, 0.05),
    "stuck_steps": Int(1, 1000),
    "spiral_pitch": Float(1e-5, 0.01),
    "spiral_step": Float(1e-5, 0.02),
    "stiff_trans": Float(10.0, 5000.0),
    "compliant_trans": Float(10.0, 5000.0),
    "insert_trans_z": Float(10.0, 5000.0),
    "stiff_yaw": Float(0.5, 200.0),
    "compliant_yaw": Float(0.5, 200.0),
}
# --- skills: stage 02 (02_train_vae_priors.py, common/nets.py) ---
SKILLS_SCHEMA = {
    "prior_min_log_std": Float(-10.0, 1.0),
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
}
# --- discriminator: stage 03 (03_train_discriminator.py) and task weights (common/weights.py) ---
DISCRIMINATOR_SCHEMA = {
    "hidden": List(Int(1, 4096), 1, 6),
    "steps": Int(1, 10**7),
    "batch_size": Int(1, 65536),
    "lr": Float(1e-7, 1.0),
    "held_out_fraction": Float(0.01, 0.9),
    "contact_threshold": Float(0.0, 1000.0),
}
# --- rl: stage 04 (04_train_mprrl.py, common/sac.py) ---
# The methods: the one home of their names and of what each one is (stages 04 and 05, README).
#   learner   skill (SAC over skills z, regularised towards skill priors) | flat (SAC on the 8-d action)
#   priors    per_shape (one per prior shape, task weights) | pooled | oracle (the target's own) | none
#   weights   adaptive | hardmax | uniform (common/weights.py); None for one prior or flat
#   regularizer  weighted_kl (the paper's Gamma) | product_prior (KL to the weighted product of priors)
#   discriminator  demos (trained on the experts' demos) | dynamics (on one shared probe policy's transitions)
def _skill(priors, weights=None, regularizer="weighted_kl", discriminator=None, what=""):
    return dict(learner="skill", priors=priors, weights=weights, regularizer=regularizer,
                discriminator=discriminator, what=what)


METHODS = {
    "mprrl_adaptive": _skill("per_shape", "adaptive", discriminator="demos",
                             what="MPR-RL (paper): weighted KL, softmax weights of the demo discriminator"),
    "mprrl_hardmax": _skill("per_shape", "hardmax", discriminator="demos",
                            what="MPR-RL: weighted KL, one-hot argmax of the demo discriminator"),
    "mprrl_uniform": _skill("per_shape", "uniform", what="MPR-RL: weighted KL, weights 1/m"),
    "mprrl_adaptive_pp": _skill("per_shape", "adaptive", "product_prior", "demos",
                                what="as mprrl_adaptive, KL to the product prior (no floor c in critic, alpha)"),
    "mprrl_hardmax_pp": _skill("per_shape", "hardmax", "product_prior", "demos",
                               what="as mprrl_hardmax with the product prior (one-hot: KL to one prior)"),
    "mprrl_uniform_pp": _skill("per_shape", "uniform", "product_prior",
                               what="as mprrl_uniform with the product prior"),
    "mprrl_adaptive_dyn": _skill("per_shape", "adaptive", discriminator="dynamics",
                                 what="as mprrl_adaptive, weights from the dynamics discriminator"),
    "mprrl_adaptive_dyn_pp": _skill("per_shape", "adaptive", "product_prior", "dynamics",
                                    what="dynamics discriminator and product prior together"),
    "spirl": _skill("pooled", what="SPiRL: one prior on the pooled prior-shape demos"),
    "spirl_oracle": _skill("oracle", what="SPiRL with the target shape's own skill model and prior"),
    "sac": dict(learner="flat", priors="none", weights=None, regularizer=None, discriminator=None,
                what="flat SAC from scratch (published settings)"),
    "bc_sac": dict(learner="flat", priors="none", weights=None, regularizer=None, discriminator=None,
                   what="flat SAC whose actor starts from BC on the pooled prior-shape demos"),
}
RL_METHODS = tuple(METHODS)
RL_SCHEMA = {
    "seeds": Int(1, 100),
    "episodes": Int(1, 10**6),
    "methods": List(Choice(*RL_METHODS), 1, len(RL_METHODS), unique=True),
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
    "init_alpha": Float(1e-8, 1e4),
    "target_divergence": Float(0.0, 1e4),
    "max_alpha": OrNone(Float(1e-8, 1e8)),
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
    "waypoint_seed": Int(0, 2**31 - 1),
    "prior_rollout_episodes": Int(1, 100000),
    "dpi": Int(50, 600),
    "video_every": Int(1, 1000),
    "video_width": Int(32, 1280),
}
for _section, _schema in [("env", ENV_SCHEMA), ("demos", DEMOS_SCHEMA), ("skills", SKILLS_SCHEMA),
                          ("discriminator", DISCRIMINATOR_SCHEMA), ("rl", RL_SCHEMA),
                          ("plots", PLOTS_SCHEMA)]:
    SCHEMA.update({f"{_section}.{k}": v for k, v in _schema.items()})
# Keys whose value is itself a mapping checked as a whole (not descended into).
_LEAF_MAPPINGS = {"cases"}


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


def _check_keys(flat, where):
    for key in flat:
        if key not in SCHEMA:
            section = key.split(".")[0]
            near = sorted(k for k in SCHEMA if k.startswith(section + "."))[:8]
            hint = f" (known keys in '{section}': {', '.join(near)}, ...)" if near else ""
            raise ConfigError(f"{where}: unknown key '{key}'{hint}")


def parse_override(text):
    """'demos.per_shape=5' -> ('demos.per_shape', 5); values are read as YAML scalars/lists."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' is not of the form key=value")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw != "" else ""
    except yaml.YAMLError as e:
        raise ConfigError(f"override '{text}': cannot read value ({e})") from None
    return key.strip(), value


def load(profile="default", overrides=(), params_path=PARAMS_PATH):
    """Resolve params.yaml + profile + overrides ('key=value' strings or a dict) into a Config."""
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
    flat = _flatten(raw)
    _check_keys(flat, str(params_path.name))
    missing = sorted(set(SCHEMA) - set(flat))
    if missing:
        raise ConfigError(f"{params_path.name}: missing keys {missing}")
    if profile != "default":
        if profile not in profiles:
            raise ConfigError(f"unknown profile '{profile}' (params.yaml has: default, "
                              f"{', '.join(profiles)})")
        prof = _flatten(profiles[profile] or {})
        _check_keys(prof, f"profile '{profile}'")
        flat.update(prof)
    if isinstance(overrides, dict):
        items = list(_flatten(overrides).items())
    else:
        items = [parse_override(o) for o in overrides]
    for key, value in items:
        head, _, rest = key.partition(".")
        if head in _LEAF_MAPPINGS and rest:  # e.g. cases.hexagon=[circle, square]
            flat[head] = {**flat[head], rest: value}
            continue
        _check_keys({key: value}, "override")
        flat[key] = value
    flat = {key: SCHEMA[key](key, v) for key, v in flat.items()}
    cfg = _unflatten(flat)
    cfg["profile"] = profile
    return cfg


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
                        help="dotted overrides of params.yaml, e.g. demos.per_shape=5 seed=7")
    parser.add_argument("--profile", default="default",
                        help="a profile of params.yaml merged over the defaults (e.g. smoke)")
    parser.add_argument("--params", default=str(PARAMS_PATH), help="the parameter file")
    # Overrides may stand anywhere among the options, in several groups: plain parse_args takes one
    # contiguous group only ("unrecognized arguments"), so every caller gets the intermixed parse.
    parser.parse_args = parser.parse_intermixed_args
    return parser


def from_cli(parser, argv=None):
    """Parse the command line and resolve the config; on a bad value print it and exit 2."""
    args = parser.parse_args(argv)
    try:
        cfg = load(args.profile, args.overrides, args.params)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    print(f"# resolved config (profile: {args.profile})")
    print(dump(cfg), end="", flush=True)
    return args, cfg
