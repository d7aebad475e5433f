"""The domains: families of tasks that share states and actions and differ in dynamics.

A domain is a package domains/<name>/ with a section `<name>:` in params.yaml. The stages ask it for
what they need (`get(cfg.domain)`) and know nothing else of it; adding a domain means adding its
package and its section, not editing stages 02-04. Its module domain.py provides:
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
  gates_figures(cfg, results_dir)     optional: markdown lines of the domain's figures of stage 03b
  results(cfg, runs, results_dir)     optional: {case: [markdown lines]} of the domain's own figures and
                        tables (stage 05); runs is {(case, method): [Run(seed, dir, progress, evals)]}
and a schema module domains/<name>/schema.py with SCHEMA ({dotted key: validator} of its own keys),
ORACLE_WEIGHTS = True if domain.py has oracle_weights, and optionally check(cfg) (the constraints across keys of the
resolved config, raising infra.config.ConfigError: the maze's geometry), that imports nothing heavy: the config
reads it before any stage runs.
"""
import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
import importlib

DOMAINS = ("peg", "maze")


def get(name):
    """The domain's interface, domains/<name>/domain.py (imports its simulator)."""
    return importlib.import_module(f"domains.{name}.domain")


def domain_schema(name):
    """{dotted key: validator} of a domain's own keys of params.yaml."""
    return importlib.import_module(f"domains.{name}.schema").SCHEMA


def domain_tasks(cfg):
    """The task names of the resolved config's domain (fixed, or data of its config)."""
    schema = importlib.import_module(f"domains.{cfg['domain']}.schema")
    return tuple(schema.tasks(cfg)) if hasattr(schema, "tasks") else tuple(schema.TASKS)


def domain_check(cfg):
    """The domain's constraints across keys of the resolved config (schema.check), if it has any."""
    schema = importlib.import_module(f"domains.{cfg['domain']}.schema")
    if hasattr(schema, "check"):
        schema.check(cfg)


def domain_has_oracle_weights(name):
    """The domain defines oracle_weights (its schema says so, ORACLE_WEIGHTS = True: the config reads it without
    importing the simulator; a test checks the two agree)."""
    return getattr(importlib.import_module(f"domains.{name}.schema"), "ORACLE_WEIGHTS", False)


def weight_rule(cfg, case, method, m, discriminator=None, seed=0):
    """A skill-space method's weight rule (learners/weights.py) over its m priors, as stage 04 runs it and stage 05
    replays it: the method's rule, or uniform over its one prior; the privileged oracle's function of the state
    from the domain's oracle_weights; a learning rule's net on the domain's weight_features of the scaled
    observation, if it has them, its init and batches drawn from `seed` (ASPiRe's weight net too: all of the scaled
    observation, as its code's). The critic rules (weights.CRITIC_RULES) get the agent's critic later (attach)."""
    from infra.config import METHODS  # imported here: the config reads this module before any stage runs
    from learners import weights
    rule, domain = METHODS[method]["weights"] or "uniform", get(cfg.domain)
    oracle = domain.oracle_weights(cfg, case) if rule == "oracle" else None
    net = weights.net_settings(cfg.rl, domain.obs_scale(cfg.env), getattr(domain, "weight_features", None),
                               seed=seed) if rule in weights.LEARNING_RULES else None
    aspire = weights.aspire_settings(cfg.rl, domain.obs_scale(cfg.env), seed=seed) if rule == "aspire" else None
    return weights.make_rule(rule, m, discriminator=discriminator, oracle=oracle, bayes_decay=cfg.rl.bayes_decay,
                             bayes_floor=cfg.rl.bayes_floor, net=net, critic_temperature=cfg.rl.critic_w_temperature,
                             aspire=aspire)


def method_rule(cfg, case, method):
    """(the case's prior shapes, weight rule) of a skill-space method, its discriminator loaded when it has one: the
    rule a run's checkpoint restores (rollout.restore_rule) for stage 05 and the development tools."""
    from infra import artifacts
    from infra.config import METHODS
    from learners import nets
    spec = METHODS[method]
    shapes, disc = list(cfg.cases[case]), None
    if spec["discriminator"]:
        disc, _ = nets.load_discriminator(artifacts.require(artifacts.discriminator_path(cfg, case,
                                                                                      spec["discriminator"])))
    return shapes, weight_rule(cfg, case, method, len(shapes), disc)


def weighted_prior_rule(cfg, case, method):
    """method_rule of a method with the weighted-prior start, else None: what stage 05 replays its policy with
    (rollout.deterministic_actor loads the rule's state from the run's checkpoint)."""
    from infra.config import METHODS
    return method_rule(cfg, case, method) if METHODS[method]["start"] == "weighted_prior" else None
