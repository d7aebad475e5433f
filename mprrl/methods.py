"""The methods: the one home of their names and of what each one is, and the weight rule a method acts with.

A method is a row of the grid (`rl.methods` in params.yaml): a frozen Method, found here by its name. Stage 04
trains it, stage 05 reads it, and a new row is one more entry of METHODS. What each field means:
  learner        skill (SAC over skills z, regularised towards skill priors) | flat (SAC on the env's action)
  priors         per_task (one per prior task, task weights) | pooled | oracle (the target's own) | none
  weights        the weight rule (mprrl/learners/weights.py RULES): adaptive | hardmax | uniform (the paper's),
                 bayes | oracle (privileged: the domain's oracle_weights) | evidence | learned (w(s), a net
                 trained across episodes: LEARNING_RULES) | critic | aspire (w(s) from the agent's critic:
                 CRITIC_RULES); None for one prior or flat
  regularizer    weighted_kl (the paper's Gamma) | product_prior (KL to the weighted product of priors)
  discriminator  demos (trained on the experts' demos) | dynamics (on one shared probe policy's transitions)
  start          how pi(z|s) starts: prior_copy (a copy of one prior's network, rl.policy_init: the pooled prior
                 for mprrl and spirl, the own prior for the oracle; the paper's) | weighted_prior (the w-weighted
                 product of the priors at s plus a residual MLP whose last layer starts at zero,
                 rl.residual_hidden: the _wps methods, beyond the paper; docs/method.md) | None (flat)
  what           one line for the tables and the README

This module is the composition layer: it sits above infra, the learners and the domains, and imports the learners
only inside the rule builders, so that reading the registry (the config does) loads no torch.
"""
import dataclasses
import math
from pathlib import Path

from mprrl import domains
from mprrl.infra import layout


@dataclasses.dataclass(frozen=True)
class Method:
    learner: str
    priors: str
    weights: str | None = None
    regularizer: str | None = None
    discriminator: str | None = None
    what: str = ""
    start: str | None = None

    def as_dict(self):
        return dataclasses.asdict(self)


def _skill(priors, weights=None, regularizer="weighted_kl", discriminator=None, what="", start="prior_copy"):
    return Method("skill", priors, weights, regularizer, discriminator, what, start)


def _flat(what):
    return Method("flat", "none", what=what)


def _wps(base):
    """The method `base` with the weighted-prior start (beyond the paper): pi(z|s) = pi*(w(s), priors at s) + a
    residual MLP, so it follows the weights from the first episode, and the regulariser, KL(pi || pi*), acts on the
    residual only. The product-prior form: the weighted KL's floor c(s) would enter the critic's value and pay the
    agent for states where the weights are sure (c = 0), a shut gate among them (docs/method.md)."""
    return dataclasses.replace(METHODS[base], start="weighted_prior", regularizer="product_prior",
                               what=f"as {base}, the policy starts at the weighted prior (pi* of the weights and priors "
                                    "at s + a residual MLP; regularised by KL(pi || pi*); beyond the paper)")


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
                                 "evidence, carried across the episode's skills"),
    "mprrl_oracle_w": _skill("per_task", "oracle",
                             what="privileged diagnostic beyond the paper: weighted KL, the domain's oracle weights "
                                  "(maze: G4's room rule; peg: the best prior per raw-yaw bin), pooled start as the other "
                                  "mprrl rows"),
    "mprrl_evidence_w": _skill("per_task", "evidence", discriminator="dynamics",
                               what="beyond the paper: weighted KL, w(s) = softmax g(s), a net regressing the dynamics "
                                    "discriminator's discounted evidence-to-go along the agent's own episodes"),
    "mprrl_learned_w": _skill("per_task", "learned", discriminator="dynamics",
                              what="beyond the paper: weighted KL, w(s) = softmax g(s) fitted to softmax of the dynamics "
                                   "discriminator's evidence over the next transitions (the local reference)"),
    "mprrl_critic_w": _skill("per_task", "critic",
                             what="beyond the paper: weighted KL, w(s) = softmax over priors of the critic's value of "
                                  "each prior's mean skill at s (in the spirit of CUP)"),
    "aspire": _skill("per_task", "aspire",
                     what="peer (ASPiRe, Xu et al. 2022): weighted KL (its raw_kl form), w(s) its adaptive weight "
                          "module, trained on the critic's value of the composite prior; the kit's learner around it"),
    "spirl": _skill("pooled", what="SPiRL: one prior on the pooled prior-task demos"),
    "spirl_oracle": _skill("oracle", what="SPiRL with the target task's own skill model and prior"),
    "sac": _flat("flat SAC from scratch (published settings)"),
    "bc_sac": _flat("flat SAC whose actor starts from BC on the pooled prior-task demos"),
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
    if METHODS[method].priors == "per_task":
        bounds.append(rl.multi_prior_max_alpha)
    return min([math.inf] + [b for b in bounds if b is not None])


# ---- the artifacts a method reads ----
def oracle_diagnostic(domain, method):
    """progress.csv's w_oracle_agreement is logged for this method: one prior per task, on a domain with
    oracle_weights (G7's measurement of the weights on the agent's own states; the oracle is read for it only)."""
    return METHODS[method].priors == "per_task" and hasattr(domain, "oracle_weights")


def rule_inputs(cfg, case, method):
    """The files a method's weight rule reads to act: its discriminator, and the domain's oracle tables for the
    privileged oracle rule (e.g. the peg's yaw table, stage 03b's)."""
    spec, domain = METHODS[method], domains.get(cfg.domain)
    disc = [layout.discriminator_path(cfg, case, spec.discriminator)] if spec.discriminator else []
    reads_oracle = spec.weights == "oracle" and hasattr(domain, "oracle_inputs")
    return disc + (domain.oracle_inputs(cfg, case) if reads_oracle else [])


def method_inputs(cfg, case, method):
    """The artifact files a method needs to act and learn: a run without one of them does not start."""
    spec, skills = METHODS[method], Path(cfg.artifacts_dir) / "skills"
    if spec.learner == "flat":
        return [skills / case / layout.BC_POLICY] if method == "bc_sac" else []
    if spec.priors == "oracle":
        return [skills / f"oracle_{case}" / layout.SKILL_MODEL]
    return [skills / case / layout.SKILL_MODEL] + rule_inputs(cfg, case, method)


def diagnostic_inputs(cfg, case, method):
    """The files only a logged diagnostic reads (the oracle's tables behind w_oracle_agreement), beyond
    method_inputs: optional, a run without them logs the diagnostic as missing and acts the same."""
    domain = domains.get(cfg.domain)
    if METHODS[method].weights == "oracle" or not oracle_diagnostic(domain, method):
        return []
    return domain.oracle_inputs(cfg, case) if hasattr(domain, "oracle_inputs") else []


def skill_model_path(cfg, case, method):
    """The skill model whose decoder a skill-space method acts through (as stage 04's method_inputs)."""
    folder = f"oracle_{case}" if METHODS[method].priors == "oracle" else case
    return layout.skills_dir(cfg, folder) / layout.SKILL_MODEL


# ---- the weight rule a method acts with ----
def weight_rule(cfg, case, method, m, discriminator=None, seed=0):
    """A skill-space method's weight rule (learners/weights.py) over its m priors, as stage 04 runs it and stage 05
    replays it: the method's rule, or uniform over its one prior; the privileged oracle's function of the state
    from the domain's oracle_weights; a learning rule's net on the domain's weight_features of the scaled
    observation, if it has them, its init and batches drawn from `seed` (ASPiRe's weight net too: all of the scaled
    observation, as its code's). The critic rules (weights.CRITIC_RULES) get the agent's critic later (attach)."""
    from mprrl.learners import weights  # torch: only where a rule is built
    rule, domain = METHODS[method].weights or "uniform", domains.get(cfg.domain)
    oracle = domain.oracle_weights(cfg, case) if rule == "oracle" else None
    net = weights.net_settings(cfg.rl, domain.obs_scale(cfg.env), getattr(domain, "weight_features", None),
                               seed=seed) if rule in weights.LEARNING_RULES else None
    aspire = weights.aspire_settings(cfg.rl, domain.obs_scale(cfg.env), seed=seed) if rule == "aspire" else None
    return weights.make_rule(rule, m, discriminator=discriminator, oracle=oracle, bayes_decay=cfg.rl.bayes_decay,
                             bayes_floor=cfg.rl.bayes_floor, net=net, critic_temperature=cfg.rl.critic_w_temperature,
                             aspire=aspire)


def method_rule(cfg, case, method):
    """(the case's prior tasks, weight rule) of a skill-space method, its discriminator loaded when it has one: the
    rule a run's checkpoint restores (rollout.restore_rule) for stage 05 and the development tools."""
    from mprrl import loading  # torch: only where a rule is built
    from mprrl.infra import artifacts
    spec = METHODS[method]
    tasks, disc = list(cfg.cases[case]), None
    if spec.discriminator:
        disc, _ = loading.discriminator(artifacts.require(layout.discriminator_path(cfg, case,
                                                                                      spec.discriminator)))
    return tasks, weight_rule(cfg, case, method, len(tasks), disc)


def weighted_prior_rule(cfg, case, method):
    """method_rule of a method with the weighted-prior start, else None: what stage 05 replays its policy with
    (rollout.deterministic_actor loads the rule's state from the run's checkpoint)."""
    return method_rule(cfg, case, method) if METHODS[method].start == "weighted_prior" else None
