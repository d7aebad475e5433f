"""Task weights w_i over the m prior tasks (SPEC sections 5 and 12); every rule's weights sum to 1.

A weight rule is set at an episode's start and updated after each skill:
  rule.reset(obs) -> w                        the weights of the episode's first skill
  rule.update(obs, act, next_obs) -> w        the weights of the next skill, from the H (or fewer) transitions
                                              of the skill just executed ([n, ...] arrays)
  rule.state_dict(), rule.load_state_dict(d)  what it carries across episodes (stage 04's checkpoints)
make_rule(name, ...) builds one by name (RULES). The paper's rules, from the discriminator D:
  adaptive  softmax of D          hardmax  one-hot of the most likely prior task          uniform  1/m
The weights for the next skill come from the last skill's transitions (open choice, made here): D's softmax
averaged over them, p = mean_t softmax(D(s_t, a_t, s_t+1)); adaptive uses p, hardmax the one-hot of argmax p.
Averaging (rather than using only the very last transition) smooths one-step noise, and a skill that touched
the hole in any of its steps still counts: in free space D is near uniform, so contact steps decide the argmax.
At an episode's start there is no transition yet and the weights are uniform.

Beyond the paper (SPEC section 12):
  bayes   a filter over D's evidence, carried across the episode's skills: per transition
          L <- decay * L + log((1 - floor) * softmax D + floor / m) + log m, w = softmax(L); L = 0 at the start.
          The floor bounds what one transition can say (a confident wrong D costs at most log(m / floor)), the
          decay forgets old evidence (the ball leaves the wall that told the mazes apart).
  oracle  privileged: w = weights_of(s) at the episode's start and at each skill's last state, from a function
          of the state the caller passes (a domain's oracle_weights: the learners know no domain).
"""
import numpy as np
import torch

MODES = ("adaptive", "hardmax", "uniform")  # the paper's rules (task_weights)
RULES = MODES + ("bayes", "oracle")


def task_weights(logits, mode):
    """logits [..., m] (torch) -> weights [..., m], each row summing to 1."""
    if mode == "adaptive":
        return torch.softmax(logits, dim=-1)
    if mode == "hardmax":
        return torch.nn.functional.one_hot(logits.argmax(-1), logits.shape[-1]).to(logits.dtype)
    if mode == "uniform":
        return torch.full_like(logits, 1.0 / logits.shape[-1])
    raise ValueError(f"unknown weight mode {mode!r}; expected one of {MODES}")


def uniform_weights(m):
    """The weights at an episode's start: 1/m each, float32 [m]."""
    return np.full(m, 1.0 / m, dtype=np.float32)


def _as_rows(x):
    return torch.as_tensor(np.asarray(x, dtype=np.float32)).reshape(-1, x.shape[-1])


@torch.no_grad()
def transition_probs(discriminator, obs, act, next_obs):
    """softmax D per transition: obs, next_obs [n, obs_dim], act [n, act_dim] (numpy or torch) -> torch [n, m]."""
    return torch.softmax(discriminator(_as_rows(obs), _as_rows(act), _as_rows(next_obs)), dim=-1)


@torch.no_grad()
def next_skill_weights(discriminator, obs, act, next_obs, mode):
    """The weights for the next skill from the last skill's transitions (the paper's rules).

    obs, next_obs [n, obs_dim] and act [n, act_dim] (numpy or torch; n = the transitions of the
    skill just executed, H or fewer) -> float32 numpy [m]. See the module docstring for the rule.
    """
    if mode == "uniform":
        return uniform_weights(discriminator.num_tasks)
    mean_probs = transition_probs(discriminator, obs, act, next_obs).mean(0)
    return task_weights(mean_probs.log(), mode).numpy().astype(np.float32)


# ---- the rules: reset(obs) -> w, update(obs, act, next_obs) -> w, state_dict / load_state_dict ----
class UniformRule:
    """1/m throughout (mprrl_uniform; m = 1 for SPiRL and the oracle prior)."""

    def __init__(self, m):
        self.m = m

    def reset(self, obs):
        return uniform_weights(self.m)

    def update(self, obs, act, next_obs):
        return uniform_weights(self.m)

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


class DiscriminatorRule:
    """The paper's adaptive / hardmax: uniform at the start, then next_skill_weights of each skill."""

    def __init__(self, discriminator, mode):
        self.discriminator, self.mode = discriminator, mode

    def reset(self, obs):
        return uniform_weights(self.discriminator.num_tasks)

    def update(self, obs, act, next_obs):
        return next_skill_weights(self.discriminator, obs, act, next_obs, self.mode)

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


class BayesFilter:
    """The decayed, floored log-evidence of D over the episode's transitions (module docstring); float64."""

    def __init__(self, discriminator, decay, floor):
        self.discriminator, self.decay, self.floor = discriminator, decay, floor
        self.m = discriminator.num_tasks
        self.log_evidence = np.zeros(self.m)

    def weights(self):
        return torch.softmax(torch.as_tensor(self.log_evidence), 0).numpy().astype(np.float32)

    def reset(self, obs):
        self.log_evidence = np.zeros(self.m)
        return self.weights()

    def update(self, obs, act, next_obs):
        probs = transition_probs(self.discriminator, obs, act, next_obs).double().numpy()
        for p in probs:  # in the order the transitions happened
            self.log_evidence = (self.decay * self.log_evidence + np.log((1 - self.floor) * p + self.floor / self.m)
                                 + np.log(self.m))
        return self.weights()

    def state_dict(self):
        return {"log_evidence": self.log_evidence.copy()}

    def load_state_dict(self, state):
        self.log_evidence = np.array(state["log_evidence"], dtype=np.float64)


class OracleRule:
    """Privileged: w = weights_of(s) at the start and at the state each skill ends in (the next skill's start)."""

    def __init__(self, weights_of):
        self.weights_of = weights_of

    def reset(self, obs):
        return np.asarray(self.weights_of(np.asarray(obs)), dtype=np.float32)

    def update(self, obs, act, next_obs):
        return np.asarray(self.weights_of(np.asarray(next_obs)[-1]), dtype=np.float32)

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


def make_rule(name, m, discriminator=None, oracle=None, bayes_decay=None, bayes_floor=None):
    """The weight rule `name` (RULES) over m prior tasks. adaptive, hardmax and bayes read `discriminator`;
    oracle calls `oracle(obs) -> w [m]`; bayes takes its decay and floor (params.yaml rl.bayes_*)."""
    needs = {"adaptive": discriminator, "hardmax": discriminator, "bayes": discriminator, "oracle": oracle}
    if name not in RULES:
        raise ValueError(f"unknown weight rule {name!r}; expected one of {RULES}")
    if name in needs and needs[name] is None:
        what = "an oracle function" if name == "oracle" else "a discriminator"
        raise ValueError(f"weight rule {name!r} needs {what}")
    if name == "uniform":
        return UniformRule(m)
    if name == "oracle":
        return OracleRule(oracle)
    if discriminator.num_tasks != m:
        raise ValueError(f"the discriminator tells {discriminator.num_tasks} tasks apart, the rule weighs {m}")
    if name == "bayes":
        return BayesFilter(discriminator, bayes_decay, bayes_floor)
    return DiscriminatorRule(discriminator, name)
