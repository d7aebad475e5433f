"""Configuration machinery: `params.yaml` + a profile + command-line overrides, validated against a schema.

This module knows no key of its own: the kit's keys, its methods and its domains come in as a Schema
(mprrl/config.py builds the kit's), so infra names no domain and no method.

Later wins: params.yaml's top level, its domain's section, the profile's, the command line's dotted overrides
(mprrl/config.py says it with examples). An artifacts_dir set later than results_dir takes the results with it.

Every key must be declared in the schema with its type and range; an unknown key, a wrong type or an
out-of-range value raises ConfigError naming the key, and so does the schema's check across keys. Stage scripts
turn that into a one-line message and exit code 2 before anything is written (`from_cli`).
"""
import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from mprrl.infra import numerics

ROOT = Path(__file__).resolve().parents[2]  # the checkout: params.yaml, the stages, results/
PARAMS_PATH = ROOT / "params.yaml"


class ConfigError(ValueError):
    pass


@dataclass(frozen=True)
class Schema:
    """What `load` validates against.
      domains        the names params.yaml may hold a section for (`peg:`, `maze:`)
      keys           domain -> {dotted key: validator}: every key of a config of that domain
      leaf_mappings  keys whose value is a mapping checked as a whole, not descended into (e.g. `cases`)
      check          cfg -> None, raising ConfigError: the constraints across keys of the resolved config"""
    domains: tuple
    keys: object
    leaf_mappings: frozenset = frozenset()
    check: object = field(default=lambda cfg: None)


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
# Loading, merging, validating
# ----------------------------------------------------------------------------------------------
def _flatten(d, leaves, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in leaves:
            out.update(_flatten(v, leaves, key + "."))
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


def _split_domains(raw, where, domains):
    """(the shared part, {domain: its section}) of params.yaml's top level or of a profile."""
    raw = dict(raw or {})
    sections = {d: raw.pop(d) or {} for d in domains if d in raw}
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


def load(schema, profile="default", overrides=(), params_path=PARAMS_PATH):
    """Resolve params.yaml + profile + overrides ('key=value' strings or a dict) into a Config, validated by
    `schema` (a Schema).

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
    domains, leaves = schema.domains, schema.leaf_mappings
    shared, sections = _split_domains(raw, params_path.name, domains)
    if profile != "default" and profile not in profiles:
        raise ConfigError(f"unknown profile '{profile}' (params.yaml has: default, {', '.join(profiles)})")
    prof_shared, prof_sections = _split_domains(profiles.get(profile), f"profile '{profile}'", domains)
    if isinstance(overrides, dict):
        items = list(_flatten(overrides, leaves).items())
    else:
        items = [parse_override(o) for o in overrides]
    domain = next((v for k, v in reversed(items) if k == "domain"), prof_shared.get("domain", shared.get("domain")))
    Choice(*domains)("domain", domain)
    keys = schema.keys(domain)

    flat = _flatten(shared, leaves) | _flatten(sections.get(domain, {}), leaves)
    _check_keys(flat, keys, f"{params_path.name} (domain {domain})")
    missing = sorted(set(keys) - set(flat))
    if missing:
        raise ConfigError(f"{params_path.name}: missing keys {missing} (domain {domain})")
    prof = _flatten(prof_shared, leaves) | _flatten(prof_sections.get(domain, {}), leaves)
    _check_keys(prof, keys, f"profile '{profile}' (domain {domain})")
    flat.update(prof)
    set_at = {key: "profile" for key in prof}  # where each key was last set (for results_dir's rule)
    for key, value in items:
        head, _, rest = key.partition(".")
        if head in domains and rest:  # <domain>.key=value: only for that domain
            if head != domain:
                continue
            key = rest
        leaf = next((m for m in leaves if key.startswith(m + ".")), None)
        if leaf:  # one entry of a mapping, e.g. cases.hexagon=[circle, square]
            flat[leaf] = {**flat[leaf], key[len(leaf) + 1:]: value}
            continue
        _check_keys({key: value}, keys, "override")
        flat[key], set_at[key] = value, "command line"
    _results_follow_artifacts(flat, set_at)
    flat = {key: keys[key](key, v) for key, v in flat.items()}
    cfg = _unflatten(flat)
    schema.check(cfg)
    cfg["profile"] = profile
    return cfg


def _results_follow_artifacts(flat, set_at):
    """A scratch run never writes into the committed results: where artifacts_dir is set later than results_dir
    (a profile over params.yaml, the command line over both), results_dir becomes <artifacts_dir>/results."""
    rank = {None: 0, "profile": 1, "command line": 2}
    if rank[set_at.get("artifacts_dir")] > rank[set_at.get("results_dir")]:
        flat["results_dir"] = str(Path(str(flat["artifacts_dir"])) / "results")


def profile_domains(domains, profile="default", params_path=PARAMS_PATH):
    """The domains a profile runs: the one it names (`domain:`, e.g. v1 is the peg's), else every one of
    `domains` that params.yaml has a section for, in the order of its sections."""
    raw = yaml.safe_load(Path(params_path).read_text()) or {}
    named = ((raw.get("profiles") or {}).get(profile) or {}).get("domain")
    return [named] if named else [key for key in raw if key in domains]


def section_defaults(domain, section, schema, overrides=(), params_path=PARAMS_PATH):
    """params.yaml's default `<section>` of `domain` (the top level's keys, then the domain's), with `overrides`
    ({key: value}) over it, each validated by its `<section>.<key>` validator of `schema` (dotted keys, a domain's
    SCHEMA): what a registered gymnasium id reads without a stage's config."""
    prefix = f"{section}."
    keys = {key.removeprefix(prefix): check for key, check in schema.items() if key.startswith(prefix)}
    raw = yaml.safe_load(Path(params_path).read_text()) or {}
    found = {**(raw.get(section) or {}), **((raw.get(domain) or {}).get(section) or {}), **dict(overrides)}
    unknown, missing = sorted(set(found) - set(keys)), sorted(set(keys) - set(found))
    if unknown:
        raise ConfigError(f"unknown key '{section}.{unknown[0]}' (known keys in '{section}': "
                          f"{', '.join(sorted(keys)[:8])}, ...)")
    if missing:
        raise ConfigError(f"{Path(params_path).name}: {domain}.{section}: missing keys {missing}")
    return Config({k: keys[k](f"{section}.{k}", v) for k, v in found.items()})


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


def from_cli(schema, parser, argv=None):
    """Parse the command line and resolve the config against `schema`; on a bad value print it and exit 2. With -v
    print the whole config; a stage names the config.yaml it saves it to either way (artifacts.save_config)."""
    try:
        numerics.check()  # every stage: numpy and torch loaded under the pinned CPU numerics
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    args = parser.parse_args(argv)
    try:
        cfg = load(schema, args.profile, args.overrides, args.params)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    if args.verbose:
        print(f"# resolved config (profile: {args.profile})")
        print(dump(cfg), end="", flush=True)
    return args, cfg
