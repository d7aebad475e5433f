"""The domains: families of tasks that share states and actions and differ in dynamics.

A domain is a package with a schema.py, a domain.py and a section `<name>:` in params.yaml. The registry finds
it in mprrl/domains/, or in a folder named by $MPRRL_DOMAIN_PATH (tests/domains/template: a domain with the
required hooks only). The stages ask it for what they need (`get(cfg.domain)`) and know nothing else of it:
adding a domain means adding its package and its section, no edit elsewhere. Its module domain.py provides:
  TASKS or tasks(cfg)   the task names (cases pick a target and its priors among them)
  OBS_DIM, ACT_DIM      observation and action sizes (OBS_DIM: the default profile's, if settings change it)
  obs_scale(env_cfg)    fixed scales the networks divide observations by (O(1) inputs); its length is the
                        observation's size under env_cfg
  obs_dim(env_cfg)      optional: the observation's size under env_cfg where settings change it (peg:
                        env.observe_setpoint); a stage reads it, else OBS_DIM
  CODE                  {"env": [files], "expert": [files]}: what its env and expert depend on (fingerprints);
                        with oracle_weights also "oracle": [files] (what it runs)
  FIT_CHANNELS          optional: {name: action index} whose sign over a skill's H actions stage 02's fit
                        metrics compare between the decoded prior mean and the demo (peg: {"yaw": 3})
  make_env(task, env_cfg, starts="task", render_mode=None)   a gymnasium.Env with info["success"] and
                        EPISODE_INFO, the keys of an episode's last info that stage 04 logs besides success;
                        starts: "task" (the task's starts), "demos" (stage 01's demos), "probe" (its probes)
  make_expert(env, demos_cfg, probe=False)   .reset(rng), .act(obs): the scripted expert or the probe
                        policy of the dynamics discriminator (one policy for every task)
  split(cfg, priors, obs, act, next_obs)   (bool mask [n], (name in, name out)): the split of D's table
  dynamics_classes(cfg, priors, obs, act, next_obs)   optional: int [n, m], tasks with one class at a
                        transition have the same dynamics there (stage 03's dynamics_accuracy; the gate)
  oracle_weights(cfg, case)   optional: privileged task weights, a function obs -> float32 [m] over cfg.cases[case]
                        (None if the case has none), for the diagnostic method mprrl_oracle_w; a domain without
                        it cannot run that method (stage 04: a config error). The maze: G4's region switch;
                        the peg: the best prior of the raw yaw's bin. Where it exists, stage 04 also logs
                        w_oracle_agreement of every per-task method (a diagnostic, never used to act or train)
  oracle_inputs(cfg, case)    optional, with oracle_weights: the artifact files it reads (stage 04 checks and hashes
                        them). The peg: its yaw table, measured by stage 03b (its gates hook)
  weight_features(x)    optional: the features of the scaled observation x = obs / obs_scale [..., obs_dim] that the
                        learned state weights (weights.LEARNING_RULES) read; without it, all of x. With it CODE has
                        "features": [files]. The maze: the position (x, y)
  gates(cfg, case, skill_model, reset_seeds)   optional: rows of the domain's own gates (stage 03b)
and an optional module figures.py (report code, read by stages 03b and 05 only: see figures(name)) with
  gates_figures(cfg, results_dir)     optional: markdown lines of the domain's figures of stage 03b
  results(cfg, runs, results_dir)     optional: {case: [markdown lines]} of the domain's own figures and
                        tables (stage 05); runs is {(case, method): [report.runs.Run]}
and a schema module mprrl/domains/<name>/schema.py with SCHEMA ({dotted key: validator} of its own keys),
ORACLE_WEIGHTS = True if domain.py has oracle_weights, and optionally check(cfg) (the constraints across keys of the
resolved config, raising infra.config.ConfigError: the maze's geometry), LEAF_MAPPINGS (keys whose value is a mapping
read whole: the maze's env.layouts) and TASKS or tasks(cfg); it imports nothing heavy: the config reads it before
any stage runs.
"""
import importlib.util
import os
import pkgutil
import sys
from pathlib import Path

SEARCH_PATH = "MPRRL_DOMAIN_PATH"  # folders of further domain packages (os.pathsep between them), beside this one


def _packages_in(folder):
    """{name: importable package} of the subpackages of `folder` that have a schema.py and a domain.py."""
    folder = Path(folder)
    return {info.name: info.name for info in pkgutil.iter_modules([str(folder)])
            if info.ispkg and (folder / info.name / "schema.py").is_file()
            and (folder / info.name / "domain.py").is_file()}


def _found():
    """{domain name: its package}: this folder's, then those of the folders in $MPRRL_DOMAIN_PATH."""
    found = {name: f"{__name__}.{name}" for name in _packages_in(Path(__file__).parent)}
    for folder in filter(None, os.environ.get(SEARCH_PATH, "").split(os.pathsep)):
        for name, package in _packages_in(folder).items():
            if name in found:
                raise ImportError(f"{SEARCH_PATH}: domain {name!r} in {folder} is already {found[name]}")
            found[name] = package
        if folder not in sys.path:
            sys.path.append(folder)
    return found


_PACKAGES = _found()
DOMAINS = tuple(sorted(_PACKAGES))


def get(name):
    """The domain's interface, mprrl/domains/<name>/domain.py (imports its simulator)."""
    return importlib.import_module(f"{_PACKAGES[name]}.domain")


def figures(name):
    """The domain's figures module (mprrl/domains/<name>/figures.py: report code), or None if it has none."""
    if importlib.util.find_spec(f"{_PACKAGES[name]}.figures") is None:
        return None
    return importlib.import_module(f"{_PACKAGES[name]}.figures")


def _schema_module(name):
    return importlib.import_module(f"{_PACKAGES[name]}.schema")


def schema(name):
    """{dotted key: validator} of a domain's own keys of params.yaml."""
    return _schema_module(name).SCHEMA


def leaf_mappings():
    """The keys of every domain whose value is a mapping read as a whole (schema.LEAF_MAPPINGS)."""
    return [frozenset(getattr(_schema_module(name), "LEAF_MAPPINGS", ())) for name in DOMAINS]


def tasks(cfg):
    """The task names of the resolved config's domain (fixed, or data of its config)."""
    module = _schema_module(cfg["domain"])
    return tuple(module.tasks(cfg)) if hasattr(module, "tasks") else tuple(module.TASKS)


def check(cfg):
    """The domain's constraints across keys of the resolved config (schema.check), if it has any."""
    module = _schema_module(cfg["domain"])
    if hasattr(module, "check"):
        module.check(cfg)


def has_oracle_weights(name):
    """The domain defines oracle_weights (its schema says so, ORACLE_WEIGHTS = True: the config reads it without
    importing the simulator; a test checks the two agree)."""
    return getattr(_schema_module(name), "ORACLE_WEIGHTS", False)


def register_envs():
    """Register the gymnasium ids of every domain that has an ids.py (its register_envs or register_from_params):
    lazy entry points, so nothing heavy is imported until an id is made."""
    for name in DOMAINS:
        if importlib.util.find_spec(f"{_PACKAGES[name]}.ids") is None:
            continue
        ids = importlib.import_module(f"{_PACKAGES[name]}.ids")
        (getattr(ids, "register_from_params", None) or ids.register_envs)()
