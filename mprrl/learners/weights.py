"""Task weights w_i over the m prior tasks (docs/method.md, "The task weights"); every rule's weights sum to 1.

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

Beyond the paper (docs/method.md, "The weight rules"):
  bayes   a filter over D's evidence, carried across the episode's skills: per transition
          L <- decay * L + log((1 - floor) * softmax D + floor / m) + log m, w = softmax(L); L = 0 at the start.
          The floor bounds what one transition can say (a confident wrong D costs at most log(m / floor)), the
          decay forgets old evidence (the ball leaves the wall that told the mazes apart).
  oracle  privileged: w = weights_of(s) at the episode's start and at each skill's last state, from a function
          of the state the caller passes (a domain's oracle_weights: the learners know no domain).
Weights that are functions of the state, learned across episodes (LEARNING_RULES; StateWeightNet): w(s) = softmax g(x),
x the features of s / in_scale (all of it, or a domain's weight_features), g an MLP whose last layer starts at zero
(so w starts uniform), trained online, a few Adam steps after every skill, also in the warm-up, on the transitions of
the agent's own finished training episodes. Each transition's evidence is the floored log-likelihood ratio of D,
  LLR_t,i = log((1 - floor) softmax D_i(s_t, a_t, s_t+1) + floor / m) + log m   (as the Bayes filter's),
the floor bounding what one confident, wrong transition can say (at most log(m / floor) against a prior), so that
no single step dominates a sum over many. The targets:
  evidence  evidence-to-go E_t = sum_{k >= t} discount^(k - t) LLR_k, cut at the episode's end (E <- LLR + discount E(s')
            as Monte-Carlo targets); g regresses E (MSE) and w = softmax g: which prior the evidence AHEAD of s favours
  learned   the local evidence L_t = sum of LLR_k over the next `window` transitions (k = t .. t + window - 1); g by
            soft-label cross-entropy towards softmax L_t (the measured reference of docs/method.md)
Monte-Carlo rather than TD: the targets are fixed numbers of stored data, so g chases no target of its own (no
bootstrap, no target net) and one regression learns it; the price is waiting for an episode's end, at most T steps.
Weights that read the agent's critic Q (CRITIC_RULES; stage 04 attaches the critic once the agent exists):
  critic  (in the spirit of CUP, Zhang et al. 2022) w(s) = softmax_i V_i(s) / tau, V_i(s) = min_j Q_j(s, mu_i(s)) the
          critic's value of prior i's mean skill at s; tau = temperature x the spread of V across the priors (their
          std, averaged over the latest SAC batch's states), so w does not depend on Q's scale; uniform until then
  aspire  ASPiRe's adaptive weight module (Xu et al., NeurIPS 2022; real-stanford/ASPiRe, rl/component/weight_policy.py
          and rl/agents/composite_ac.py): w(s) = softmax(f(s) / T), an MLP of the scaled observation trained after every
          SAC update by one Adam step on  -E_eps[min_j Q_j(s, z)] + lambda_t mean_i (w_i - 1/m)^2,  z = mu* + sigma* eps
          a sample of the composite prior pi*(w(s)) (ASPiRe learns a decoder for the minimiser of
          sum_i w_i KL(q || p_i); for Gaussians it is the product prior, used here exactly), lambda_t annealed linearly
          from lambda to lambda_min over a number of its updates. Its settings: params.yaml rl.aspire_* (ASPiRe's
          published ones; what differs, and why: docs/method.md)
Their weights move as training goes, as the learning rules' do (FRESH_RULES): every SAC batch's w, w' are recomputed
(batch_weights); each such rule has weights_at(obs, prior_mean), its w(s) at stored states [B, ...] -> [B, m].
Evaluation episodes run a learning rule under `frozen`: it acts, but stores and learns nothing.
"""
import contextlib

import numpy as np
import torch

from mprrl.learners import nets

MODES = ("adaptive", "hardmax", "uniform")  # the paper's rules (task_weights)
LEARNING_RULES = ("evidence", "learned")  # w(s) a net trained across episodes on the discriminator's evidence
CRITIC_RULES = ("critic", "aspire")  # w(s) read from the agent's critic (attach)
FRESH_RULES = LEARNING_RULES + CRITIC_RULES  # w moves during training: weights stored at collection go stale
RULES = MODES + ("bayes", "oracle") + LEARNING_RULES + CRITIC_RULES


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


# ---- weights that are functions of the state, learned across episodes (module docstring) ----
def transition_llr(discriminator, obs, act, next_obs, floor):
    """LLR_t,i = log((1 - floor) softmax D_i + floor / m) + log m per transition: float64 numpy [n, m]."""
    return floored_llr(transition_probs(discriminator, obs, act, next_obs).double().numpy(), floor)


def floored_llr(p, floor):
    """log((1 - floor) p + floor / m) + log m of task probabilities p [n, m]: 0 where p is uniform, at most
    log(m / floor) nats against a task in one transition."""
    m = p.shape[-1]
    return np.log((1 - floor) * p + floor / m) + np.log(m)


def evidence_to_go(llr, discount):
    """E_t = LLR_t + discount E_t+1, E = 0 past the episode's last transition: llr [n, m] -> [n, m]."""
    out, ahead = np.empty_like(llr), np.zeros(llr.shape[-1])
    for t in range(len(llr) - 1, -1, -1):
        ahead = llr[t] + discount * ahead
        out[t] = ahead
    return out


def local_evidence(llr, window):
    """L_t = sum of LLR_k for k = t .. t + window - 1 (fewer at the episode's end): llr [n, m] -> [n, m]."""
    cumulative = np.concatenate([np.zeros((1, llr.shape[-1])), np.cumsum(llr, 0)])
    ends = np.minimum(np.arange(len(llr)) + window, len(llr))
    return cumulative[ends] - cumulative[:len(llr)]


# Each rule's own settings of params.yaml's rl section (net_settings, aspire_settings, make_rule's arguments): stage 04
# hashes them into the fingerprints of that rule's methods only.
_NET_KEYS = ("weight_net_hidden", "weight_net_lr", "weight_net_steps", "weight_net_batch_size", "evidence_llr_floor",
             "evidence_discount", "local_evidence_window")
RULE_KEYS = {"bayes": ("bayes_decay", "bayes_floor"), "evidence": _NET_KEYS, "learned": _NET_KEYS,
             "critic": ("critic_w_temperature",),
             "aspire": ("aspire_hidden", "aspire_lr", "aspire_temperature", "aspire_samples", "aspire_lambda",
                        "aspire_lambda_min", "aspire_anneal_updates")}


def net_settings(rl, in_scale, features=None, seed=0):
    """StateWeightNet's settings from params.yaml's rl section (their one reading), the observation's scale, the
    domain's weight_features (None: all of the scaled observation) and the seed of g's init and batches."""
    return dict(in_scale=in_scale, features=features, hidden=rl.weight_net_hidden, lr=rl.weight_net_lr,
                steps=rl.weight_net_steps, batch_size=rl.weight_net_batch_size, floor=rl.evidence_llr_floor,
                discount=rl.evidence_discount, window=rl.local_evidence_window, seed=seed)


class StateWeightNet:
    """w(s) = softmax g(features(s / in_scale)), trained towards evidence-to-go or local evidence (module docstring).

    Its state across episodes (state_dict): g, its Adam, its own RNG (batches; g's init too, drawn under a forked
    global RNG, so the agent's networks get the numbers they get under any other rule), the finished episodes'
    inputs and targets, and the running episode's inputs and LLRs, which become targets at the next reset.
    """

    def __init__(self, discriminator, kind, in_scale, features, hidden, lr, steps, batch_size, floor, discount,
                 window, seed):
        assert kind in LEARNING_RULES, kind
        self.discriminator, self.kind, self.m = discriminator, kind, discriminator.num_tasks
        self.in_scale = torch.as_tensor(np.asarray(in_scale, dtype=np.float32))
        self.features = features if features is not None else (lambda x: x)
        self.steps, self.batch_size, self.floor, self.discount, self.window = steps, batch_size, floor, discount, window
        in_dim = self.features(torch.zeros(1, len(self.in_scale))).shape[-1]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.net = nets.mlp(in_dim, self.m, hidden)
        torch.nn.init.zeros_(self.net[-1].weight)  # g = 0: w starts uniform
        torch.nn.init.zeros_(self.net[-1].bias)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.generator = torch.Generator().manual_seed(seed)
        self.inputs, self.targets = torch.zeros(0, in_dim), torch.zeros(0, self.m)
        self.episode_inputs, self.episode_llr = [], []
        self.learning = True  # False under `frozen` (evaluation episodes)

    def net_inputs(self, obs):
        return self.features(torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, len(self.in_scale))
                             / self.in_scale)

    @torch.no_grad()
    def weights_at(self, obs, prior_mean=None):
        """w(s) for a batch of observations [B, obs_dim] (numpy or torch) -> torch float32 [B, m] (prior_mean: the
        critic rule's argument, not read here)."""
        return torch.softmax(self.net(self.net_inputs(obs)), -1)

    def weights(self, obs):
        return self.weights_at(obs)[0].numpy()

    def batch_weights(self, b):
        """Today's (w(s), w(s')) of a replay batch's states."""
        return self.weights_at(b["obs"]), self.weights_at(b["next_obs"])

    def reset(self, obs):
        self.finish_episode()
        return self.weights(obs)

    def update(self, obs, act, next_obs):
        """Store the skill's transitions, train g (steps Adam steps), and return w at the next skill's start."""
        if self.learning:
            self.episode_inputs.append(self.net_inputs(obs))
            self.episode_llr.append(transition_llr(self.discriminator, obs, act, next_obs, self.floor))
            for _ in range(self.steps):
                self.train_step()
        return self.weights(np.asarray(next_obs)[-1])

    def episode_targets(self, llr):
        """The targets of one finished episode's transitions from their LLRs [n, m]."""
        if self.kind == "evidence":
            return evidence_to_go(llr, self.discount)
        return local_evidence(llr, self.window)

    def finish_episode(self):
        """The running episode's transitions, with their targets, join the training data (at the next reset)."""
        if not self.episode_llr:
            return
        targets = torch.as_tensor(self.episode_targets(np.concatenate(self.episode_llr)), dtype=torch.float32)
        self.inputs = torch.cat([self.inputs, *self.episode_inputs])
        self.targets = torch.cat([self.targets, targets])
        self.episode_inputs, self.episode_llr = [], []

    def loss(self, inputs, targets):
        """MSE to the evidence-to-go, or soft-label cross-entropy to softmax of the local evidence."""
        g = self.net(inputs)
        if self.kind == "evidence":
            return ((g - targets) ** 2).mean()
        return -(torch.softmax(targets, -1) * torch.log_softmax(g, -1)).sum(-1).mean()

    def train_step(self):
        """One Adam step on a batch of the finished episodes' transitions (none before the first episode ends)."""
        if not len(self.inputs):
            return None
        idx = torch.randint(0, len(self.inputs), (self.batch_size,), generator=self.generator)
        with torch.enable_grad():  # stage 04's episodes run under no_grad
            loss = self.loss(self.inputs[idx], self.targets[idx])
            self.optimizer.zero_grad()
            loss.backward()
        self.optimizer.step()
        return float(loss.detach())

    def state_dict(self):
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(), "inputs": self.inputs.clone(), "targets": self.targets.clone(),
                "episode_inputs": [x.clone() for x in self.episode_inputs],
                "episode_llr": [x.copy() for x in self.episode_llr]}

    def load_state_dict(self, state):
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.inputs, self.targets = state["inputs"].clone(), state["targets"].clone()
        self.episode_inputs = [x.clone() for x in state["episode_inputs"]]
        self.episode_llr = [np.array(x, dtype=np.float64) for x in state["episode_llr"]]


# ---- weights read from the agent's critic (module docstring) ----
def _uniform_rows(n, m):
    return torch.full((n, m), 1.0 / m)


class CriticRule:
    """Critic-guided: w(s) = softmax_i V_i(s) / (temperature x spread), V_i(s) = min_j Q_j(s, mu_i(s)).

    attach(critic, prior_means): the agent's twin critic (sac.TwinQ) and a function obs -> the priors' means at s
    [m, nz] (for acting; a replay batch stores them). Its state across episodes is the spread of the latest batch."""

    def __init__(self, m, temperature):
        self.m, self.temperature, self.spread = m, temperature, None
        self.critic = self.prior_means = None

    def attach(self, critic, prior_means):
        self.critic, self.prior_means = critic, prior_means

    @torch.no_grad()
    def values(self, obs, prior_mean):
        """V_i(s) = min_j Q_j(s, mu_i(s)): obs [B, obs_dim], prior_mean [B, m, nz] -> [B, m]."""
        n, m, nz = prior_mean.shape
        q = self.critic(obs.repeat_interleave(m, 0), prior_mean.reshape(n * m, nz))
        return q.min(0).values.view(n, m)

    def weights_from(self, v):
        if self.spread is None:  # no SAC batch yet: the critic has said nothing
            return _uniform_rows(len(v), self.m)
        return torch.softmax(v / (self.temperature * self.spread), -1)

    def weights_at(self, obs, prior_mean):
        """w(s) [B, m] at states obs [B, obs_dim] with the priors' means there [B, m, nz], at the latest spread."""
        return self.weights_from(self.values(torch.as_tensor(obs), prior_mean))

    def batch_weights(self, b):
        """(w(s), w(s')) of a replay batch under today's critic; the batch sets the spread."""
        v, next_v = self.values(b["obs"], b["prior_mean"]), self.values(b["next_obs"], b["next_prior_mean"])
        self.spread = max(float(v.std(-1, correction=0).mean()), 1e-6)
        return self.weights_from(v), self.weights_from(next_v)

    def weights(self, obs):
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))[None]
        return self.weights_at(x, self.prior_means(obs)[None])[0].numpy()

    def reset(self, obs):
        return self.weights(obs)

    def update(self, obs, act, next_obs):
        return self.weights(np.asarray(next_obs)[-1])

    def state_dict(self):
        return {"spread": self.spread}

    def load_state_dict(self, state):
        self.spread = state["spread"]


def aspire_settings(rl, in_scale, seed=0):
    """AspireWeights' settings from params.yaml's rl section (their one reading)."""
    return dict(in_scale=in_scale, hidden=rl.aspire_hidden, lr=rl.aspire_lr, temperature=rl.aspire_temperature,
                samples=rl.aspire_samples, lam=rl.aspire_lambda, lam_min=rl.aspire_lambda_min,
                anneal_updates=rl.aspire_anneal_updates, seed=seed)


class AspireWeights:
    """ASPiRe's adaptive weight module: w(s) = softmax(f(s / in_scale) / temperature), f trained after each SAC update
    (learn) towards the critic's value of the composite prior's samples (module docstring).

    Its state across episodes: f, its Adam, its own RNG (the samples eps; f's init drawn under a forked global RNG, so
    the agent's networks get the numbers they get under any other rule) and its update count (lambda's schedule)."""

    def __init__(self, m, in_scale, hidden, lr, temperature, samples, lam, lam_min, anneal_updates, seed):
        self.m, self.temperature, self.samples = m, temperature, samples
        self.lam, self.lam_min, self.anneal_updates = lam, lam_min, anneal_updates
        self.in_scale = torch.as_tensor(np.asarray(in_scale, dtype=np.float32))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.net = nets.mlp(len(self.in_scale), m, hidden)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.generator = torch.Generator().manual_seed(seed)
        self.updates, self.critic = 0, None

    def attach(self, critic, prior_means=None):
        self.critic = critic

    def soft_weights(self, obs):
        """softmax(f(s) / T) [B, m], with f's graph (obs [B, obs_dim] torch)."""
        return torch.softmax(self.net(torch.as_tensor(obs, dtype=torch.float32) / self.in_scale) / self.temperature, -1)

    @torch.no_grad()
    def weights_at(self, obs, prior_mean=None):
        """w(s) [B, m] at observations [B, obs_dim] (prior_mean: the critic rule's argument, not read here)."""
        return self.soft_weights(torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, len(self.in_scale)))

    def batch_weights(self, b):
        return self.weights_at(b["obs"]), self.weights_at(b["next_obs"])

    def penalty_scale(self):
        """lambda_t: lambda_min + (1 - lambda_min) max(M - t, 0) / M of lambda (ASPiRe's linear anneal)."""
        left = max(self.anneal_updates - self.updates, 0) / self.anneal_updates
        return self.lam * (self.lam_min + (1 - self.lam_min) * left)

    def loss(self, b):
        """-E_eps[min_j Q_j(s, mu* + sigma* eps)] + lambda_t mean_i (w_i - 1/m)^2 over the batch's states."""
        w = self.soft_weights(b["obs"])
        star_mean, star_log_std = nets.product_prior(b["prior_mean"], b["prior_log_std"], w)
        eps = torch.randn((self.samples, *star_mean.shape), generator=self.generator)
        z = (star_mean + star_log_std.exp() * eps).flatten(0, 1)  # [samples x B, nz]
        q = self.critic(b["obs"].repeat(self.samples, 1), z).min(0).values
        return -q.mean() + self.penalty_scale() * ((w - 1.0 / self.m) ** 2).mean(-1).mean()

    def learn(self, b):
        """One Adam step of f on a replay batch (after the SAC update, on its critic), gradients to f only."""
        params = list(self.net.parameters())
        with torch.enable_grad():
            loss = self.loss(b)
            grads = torch.autograd.grad(loss, params)
        for p, g in zip(params, grads):
            p.grad = g
        self.optimizer.step()
        self.updates += 1
        return loss.detach()

    def weights(self, obs):
        return self.weights_at(obs)[0].numpy()

    def reset(self, obs):
        return self.weights(obs)

    def update(self, obs, act, next_obs):
        return self.weights(np.asarray(next_obs)[-1])

    def state_dict(self):
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(), "updates": self.updates}

    def load_state_dict(self, state):
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.updates = state["updates"]


@contextlib.contextmanager
def frozen(rule):
    """Evaluation episodes: a learning rule acts with its w(s) but neither stores nor learns (others: unchanged)."""
    if not isinstance(rule, StateWeightNet):
        yield rule
        return
    rule.learning = False
    try:
        yield rule
    finally:
        rule.learning = True


def make_rule(name, m, discriminator=None, oracle=None, bayes_decay=None, bayes_floor=None, net=None,
              critic_temperature=None, aspire=None):
    """The weight rule `name` (RULES) over m prior tasks. adaptive, hardmax, bayes and the learning rules read
    `discriminator`; oracle calls `oracle(obs) -> w [m]`; bayes takes its decay and floor (params.yaml rl.bayes_*);
    the learning rules their net's settings (net_settings); critic its temperature, aspire its settings
    (aspire_settings): those two read the agent's critic, attached when the agent exists."""
    needs = {"adaptive": discriminator, "hardmax": discriminator, "bayes": discriminator, "oracle": oracle,
             **{r: discriminator for r in LEARNING_RULES}}
    if name not in RULES:
        raise ValueError(f"unknown weight rule {name!r}; expected one of {RULES}")
    if name in needs and needs[name] is None:
        what = "an oracle function" if name == "oracle" else "a discriminator"
        raise ValueError(f"weight rule {name!r} needs {what}")
    if name == "uniform":
        return UniformRule(m)
    if name == "oracle":
        return OracleRule(oracle)
    if name == "critic":
        return CriticRule(m, critic_temperature)
    if name == "aspire":
        return AspireWeights(m, **aspire)
    if discriminator.num_tasks != m:
        raise ValueError(f"the discriminator tells {discriminator.num_tasks} tasks apart, the rule weighs {m}")
    if name == "bayes":
        return BayesFilter(discriminator, bayes_decay, bayes_floor)
    if name in LEARNING_RULES:
        return StateWeightNet(discriminator, name, **net)
    return DiscriminatorRule(discriminator, name)
