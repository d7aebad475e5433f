"""SAC pieces shared by stage 04 and the benchmark: replay buffer, batched twin critic, regularisers, updates.

Two learners share everything but their regulariser:
- skill-space SAC (MPR-RL, SPiRL): pi(z|s) a diagonal Gaussian (`nets.GaussianMLP`), regularised by a
  divergence D(s) to m skill priors, alpha tuned towards a target divergence delta (docs/method.md, "Alpha, its target and its bound"):
    weighted_kl    D(s) = sum_i w_i KL(pi(.|s) || p_i(.|s))          (the paper: Gamma = -D)
    product_prior  D(s) = KL(pi(.|s) || pi*(.|s)), pi* prop. to prod_i p_i^{w_i}
  Both have the same gradient in pi: sum_i w_i KL(pi || p_i) = KL(pi || pi*) + c(s), c >= 0 does not
  depend on pi. They differ where D enters as a value: the critic target and the alpha loss. alpha_target
  "above_floor" tunes alpha on D - c (= KL(pi || pi*) for both): no policy gets D below c, so where
  c > delta, alpha tuned on D itself ("divergence", v1 and v2) grows without bound.
  pi(z|s) is either an MLP that starts as a copy of one prior, or (the weighted-prior start, beyond the paper)
  pi* of the weights and priors at s plus a residual MLP whose last layer starts at zero (nets.WeightedPriorPolicy):
  that pi starts at pi*, follows the weights from the first episode, and D(s) = KL(pi || pi*) (+ c) measures
  only its residual.
- flat SAC (sac, bc_sac): a tanh-squashed actor (`nets.SquashedGaussianActor`), entropy
  regularised, alpha tuned towards a target entropy (Haarnoja et al. 2018).

An update computes the losses (small named formulas below), then their gradients in closed form:
the MLPs' backward is written out in mprrl/learners/fastmlp.py, the few elementwise steps in front of it in
the update itself. It equals autograd through nn.Linear layers with the textbook losses within
float rounding (tests/test_sac.py); bench/bench_sac.py times it against Stable-Baselines3. ONE fused
Adam step then moves critic, actor and log-alpha (their losses touch disjoint parameters, so this
equals three separate steps from the same point), then Polyak. No `.item()`: metrics come back as
0-d tensors for the caller to read when it logs.
"""
import copy
import math

import torch
import torch.nn as nn

from mprrl.learners import fastmlp, nets
from mprrl.learners.nets import LOG_STD_MAX, LOG_STD_MIN, gaussian_kl, product_prior, squashed_log_prob

REGULARIZERS = ("weighted_kl", "product_prior")
ALPHA_TARGETS = ("divergence", "above_floor")  # what alpha tunes towards delta: D(s), or D(s) - c(s)
MATMUL_PRECISIONS = ("fp32", "bf16")


def set_matmul_precision(name):
    """'fp32' (default) or 'bf16': the learner's matmul operands and products rounded to bf16 (a 256-wide
    product off by about 3e-3 relative, against 2e-7 in fp32), all else in fp32. bf16 matmuls are 2x
    faster on CPUs with AVX512-BF16 or AMX (updates about 1.3x: `make bench`), much slower without."""
    assert name in MATMUL_PRECISIONS, name
    fastmlp.set_precision(name)


# ----------------------------------------------------------------------------------------------
# Replay buffer: one preallocated storage tensor, one column range per named field
# ----------------------------------------------------------------------------------------------
class ReplayBuffer:
    """A ring buffer of named fields, e.g. fields={"obs": (19,), "w": (3,), "reward": ()}.

    The task weights the agent saw for s and s' are fields like any other ("w", "next_w"), so an
    update uses the weights stored with each transition. All fields live side by side in one
    [capacity, width] tensor (self.data holds views of it), so a sample is one gather. Indices are
    drawn from torch's global RNG (saved in checkpoints), so sampling is reproducible.
    """

    def __init__(self, capacity, fields):
        self.capacity, self.size, self.pos = int(capacity), 0, 0
        widths = {k: math.prod(shape) for k, shape in fields.items()}
        self.storage = torch.zeros(self.capacity, sum(widths.values()))
        self.shapes, self.columns, start = {}, {}, 0
        for k, shape in fields.items():
            self.shapes[k], self.columns[k] = tuple(shape), slice(start, start + widths[k])
            start += widths[k]
        self.data = self._fields(self.storage)

    def _fields(self, rows):
        """{field: view of its columns of `rows`, shaped [n, *shape]}."""
        return {k: rows[:, c].view(len(rows), *self.shapes[k]) if len(self.shapes[k]) > 1 else
                rows[:, c] if self.shapes[k] else rows[:, c.start] for k, c in self.columns.items()}

    def add(self, **transition):
        """Store one transition (every field, as arrays/tensors/floats)."""
        for k, buf in self.data.items():
            buf[self.pos] = torch.as_tensor(transition[k], dtype=torch.float32)
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size):
        idx = torch.randint(0, self.size, (batch_size,))
        return self._fields(self.storage.index_select(0, idx))

    def __len__(self):
        return self.size

    def state_dict(self):
        """Only the filled part (a checkpoint of an early run stays small)."""
        return {"capacity": self.capacity, "size": self.size, "pos": self.pos,
                "data": {k: v[:self.size].contiguous().clone() for k, v in self.data.items()}}

    def load_state_dict(self, state):
        assert state["capacity"] == self.capacity, "replay capacity changed since the checkpoint"
        self.size, self.pos = state["size"], state["pos"]
        for k, v in state["data"].items():
            self.data[k][:self.size] = v


# ----------------------------------------------------------------------------------------------
# Networks as lists of (W, b) for mprrl/learners/fastmlp.py
# ----------------------------------------------------------------------------------------------
class TwinQ(nn.Module):
    """Q_j(s, a) for j = 1..n_q (default 2), all evaluated by one batched matmul per layer.

    Input is [obs / in_scale, act]; output [n_q, B]. Layer l holds W_l [n_q, d_out, d_in] and
    b_l [n_q, d_out] (nn.Linear's layout, stacked), initialised like nn.Linear (so it equals n_q
    separate `nets.mlp`s).
    """

    def __init__(self, obs_dim, act_dim, hidden, in_scale=None, n_q=2):
        super().__init__()
        scale = torch.ones(obs_dim) if in_scale is None else torch.as_tensor(in_scale, dtype=torch.float32)
        self.register_buffer("in_scale", scale.clone())
        self.obs_dim, self.n_q, dims = obs_dim, n_q, [obs_dim + act_dim, *hidden, 1]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for d_in, d_out in zip(dims[:-1], dims[1:]):
            bound = 1 / math.sqrt(d_in)  # nn.Linear's default init (kaiming_uniform(a=sqrt 5))
            self.weights.append(nn.Parameter(torch.empty(n_q, d_out, d_in).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_q, d_out).uniform_(-bound, bound)))
        self.layers = list(zip(self.weights, self.biases))

    def inputs(self, obs, act):
        """The first layer's input [n_q, B, obs_dim + act_dim] (one copy, seen by every critic)."""
        return torch.cat([obs / self.in_scale, act], -1).expand(self.n_q, -1, -1)

    def forward(self, obs, act):
        """[n_q, B] Q-values."""
        return fastmlp.forward(self.layers, self.inputs(obs, act))[-1].squeeze(-1)

    def load_from_mlps(self, mlps):
        """Copy the weights of n_q `nets.mlp` critics (nn.Sequential of Linear/ReLU) into the stack."""
        with torch.no_grad():
            for j, net in enumerate(mlps):
                for (w, b), (w_j, b_j) in zip(self.layers, mlp_layers(net)):
                    w[j], b[j] = w_j, b_j
        return self


def twin_q_from_state(state):
    """A TwinQ with the layer sizes of its state_dict, loaded (stage 05 rebuilds a run's critic from its checkpoint)."""
    ws = [state[f"weights.{l}"] for l in range(sum(k.startswith("weights.") for k in state))]
    obs_dim = len(state["in_scale"])
    critic = TwinQ(obs_dim, ws[0].shape[2] - obs_dim, [w.shape[1] for w in ws[:-1]], n_q=ws[0].shape[0])
    critic.load_state_dict(state)
    return critic


def mlp_layers(seq):
    """[(W, b)] of a `nets.mlp` (Linear, ReLU, ..., Linear): the form mprrl/learners/fastmlp.py computes."""
    mods = list(seq)
    assert (len(mods) % 2 == 1 and all(isinstance(m, nn.Linear) for m in mods[0::2])
            and all(isinstance(m, nn.ReLU) for m in mods[1::2])), "expected nets.mlp (Linear/ReLU)"
    return [(m.weight, m.bias) for m in mods[0::2]]


def gaussian_head(out, min_log_std, max_log_std=LOG_STD_MAX):
    """(mean, log_std, in_range) from a Gaussian MLP's output, as nets.GaussianMLP: log_std clamped;
    in_range marks where the clamp passes the gradient (torch.clamp's: min <= x <= max, i.e. unchanged)."""
    mean, raw = out.chunk(2, dim=-1)
    log_std = raw.clamp(min_log_std, max_log_std)
    return mean, log_std, log_std == raw


def make_target(net):
    """A frozen copy of `net` for the critic target."""
    target = copy.deepcopy(net)
    target.requires_grad_(False)
    return target


@torch.no_grad()
def polyak_update(target, online, tau):
    """target <- (1 - tau) target + tau online, all parameters in one fused call."""
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


# ----------------------------------------------------------------------------------------------
# Regularisers of skill-space SAC: pure functions on tensors (priors [B, m, nz], w [B, m])
# ----------------------------------------------------------------------------------------------
def prior_kls(mean, log_std, prior_mean, prior_log_std):
    """KL(pi(.|s) || p_i(.|s)) for each prior: mean/log_std [B, nz], priors [B, m, nz] -> [B, m]."""
    return gaussian_kl(mean.unsqueeze(-2), log_std.unsqueeze(-2), prior_mean, prior_log_std)


def weighted_kl(kls, weights):
    """sum_i w_i KL_i = -Gamma(s): kls, weights [B, m] -> [B]."""
    return (weights * kls).sum(-1)


def prior_floor(prior_mean, prior_log_std, w, star=None):
    """c(s) = sum_i w_i KL(pi* || p_i) >= 0 [B]: sum_i w_i KL(pi || p_i) - KL(pi || pi*) for every pi.
    star: pi* = product_prior(prior_mean, prior_log_std, w) if the caller has it."""
    star_mean, star_log_std = product_prior(prior_mean, prior_log_std, w) if star is None else star
    return weighted_kl(prior_kls(star_mean, star_log_std, prior_mean, prior_log_std), w)


def divergence(mean, log_std, prior_mean, prior_log_std, w, regularizer, star=None):
    """D(s) [B] of pi(.|s) = N(mean, exp(log_std)^2): the regularised divergence (module docstring).
    star: pi* = product_prior(prior_mean, prior_log_std, w) if the caller has it."""
    if regularizer == "weighted_kl":
        return weighted_kl(prior_kls(mean, log_std, prior_mean, prior_log_std), w)
    return gaussian_kl(mean, log_std, *(product_prior(prior_mean, prior_log_std, w) if star is None else star))


# ----------------------------------------------------------------------------------------------
# Losses: pure functions on tensors (q: [n_q, B]; everything else [B] unless said)
# ----------------------------------------------------------------------------------------------
def skill_critic_target(reward, done, q_next_target, div_next, alpha, gamma):
    """y = R + gamma (1 - done) (min_j Qtarget_j(s', z') - alpha D(s')), z' ~ pi(.|s')."""
    return reward + gamma * (1 - done) * (q_next_target.min(0).values - alpha * div_next)


def flat_critic_target(reward, done, q_next_target, log_prob_next, alpha, gamma):
    """y = r + gamma (1 - done) (min_j Qtarget_j(s', a') - alpha log pi(a'|s'))."""
    return reward + gamma * (1 - done) * (q_next_target.min(0).values - alpha * log_prob_next)


def critic_loss(q, y):
    """Sum over the critics of 0.5 * mean squared TD error (as SB3 / CleanRL)."""
    return 0.5 * ((q - y.unsqueeze(0)) ** 2).mean(-1).sum()


def actor_loss(q_pi_min, regulariser, alpha):
    """E[alpha D(s) - min_j Q_j(s, z)] (skill) or E[alpha log pi(a|s) - min_j Q_j(s, a)] (flat)."""
    return (alpha * regulariser - q_pi_min).mean()


def min_critic_grad(j_min, n_q, scale):
    """d(scale * sum_b min_j Q_j[b])/dQ [n_q, B]: `scale` at the smaller critic of each row, 0 elsewhere."""
    return torch.zeros(n_q, len(j_min)).scatter_(0, j_min.unsqueeze(0), scale)


# ----------------------------------------------------------------------------------------------
# Learners: networks + one optimiser; update() takes one batch from the replay buffer
# ----------------------------------------------------------------------------------------------
def make_optimizer(critic, actor, log_alpha, critic_lr, actor_lr, alpha_lr):
    """One fused Adam over three parameter groups (one optimiser step per update)."""
    groups = [{"params": list(critic.parameters()), "lr": critic_lr},
              {"params": list(actor.parameters()), "lr": actor_lr},
              {"params": [log_alpha], "lr": alpha_lr}]
    return torch.optim.Adam(groups, fused=True)


def adam_step(optimizer):
    """optimizer.step() of a fused torch.optim.Adam, without its per-call Python bookkeeping (about
    0.3 ms, as much as the kernel): the same kernel on the optimiser's own state tensors, so the
    numbers (bit for bit, tested) and the optimiser's state_dict are those of optimizer.step()."""
    if not optimizer.state:  # the first step creates the state
        return optimizer.step()
    groups = [(g, [optimizer.state[p] for p in g["params"]]) for g in optimizer.param_groups]
    torch._foreach_add_([s["step"] for _, state in groups for s in state], 1)
    for group, state in groups:
        torch._fused_adam_(group["params"], [p.grad for p in group["params"]], [s["exp_avg"] for s in state],
                           [s["exp_avg_sq"] for s in state], [], [s["step"] for s in state], amsgrad=False,
                           lr=group["lr"], beta1=group["betas"][0], beta2=group["betas"][1],
                           weight_decay=group["weight_decay"], eps=group["eps"], maximize=False)


def set_grads(layers, grads):
    for (w, b), (g_w, g_b) in zip(layers, grads):
        w.grad, b.grad = g_w, g_b


class SkillSAC:
    """Skill-space SAC with a multi-prior regulariser (m = 1: SPiRL); alpha is clamped to max_alpha.

    policy: a nets.GaussianMLP pi(z|s), or a nets.WeightedPriorPolicy (pi* of the stored priors and weights at
    each s plus a residual MLP: the weighted-prior start), whose MLP is the one updated either way.

    Batch fields: obs, z, reward (summed over the skill), next_obs, done, w, next_w and the priors'
    Gaussians at s and s' (prior_mean, prior_log_std, next_prior_mean, next_prior_log_std, each
    [m, nz]): the priors are frozen, so their outputs are computed once when a transition is stored.
    """

    def __init__(self, policy, obs_dim, latent_dim, critic_hidden, in_scale, gamma, tau, critic_lr,
                 actor_lr, alpha_lr, init_alpha, target_divergence, max_alpha=math.inf, regularizer="weighted_kl",
                 alpha_target="divergence"):
        assert regularizer in REGULARIZERS and alpha_target in ALPHA_TARGETS, (regularizer, alpha_target)
        self.policy, self.regularizer = policy, regularizer
        self.tune_above_floor = alpha_target == "above_floor" and regularizer == "weighted_kl"
        self.pi_layers, self.pi_scale = mlp_layers(policy.net.net), policy.net.in_scale
        self.weighted_prior_start = isinstance(policy, nets.WeightedPriorPolicy)  # pi = pi* + a residual MLP
        self.critic = TwinQ(obs_dim, latent_dim, critic_hidden, in_scale)
        self.critic_target = make_target(self.critic)
        self.log_alpha = torch.tensor(math.log(init_alpha), requires_grad=True)
        self.optimizer = make_optimizer(self.critic, policy, self.log_alpha, critic_lr, actor_lr, alpha_lr)
        self.gamma, self.tau, self.target_divergence = gamma, tau, target_divergence
        # SPiRL's auto-alpha has no bound, so alpha grows without limit when the policy
        # class cannot reach delta (e.g. below the floor c of the weighted KL). inf: no bound.
        self.log_max_alpha = math.log(max_alpha)

    @staticmethod
    def buffer_fields(obs_dim, latent_dim, m):
        return {"obs": (obs_dim,), "z": (latent_dim,), "reward": (), "next_obs": (obs_dim,), "done": (),
                "w": (m,), "next_w": (m,), "prior_mean": (m, latent_dim), "prior_log_std": (m, latent_dim),
                "next_prior_mean": (m, latent_dim), "next_prior_log_std": (m, latent_dim)}

    @torch.no_grad()
    def update(self, b):
        B, critic, alpha = len(b["reward"]), self.critic, self.log_alpha.exp()
        # ---- losses ----
        # the priors and weights at s' and s (rows :B are s', rows B: are s) and their product prior pi*
        priors = [torch.cat([b["next_" + k], b[k]]) for k in ("prior_mean", "prior_log_std", "w")]
        star = product_prior(*priors)
        # pi(.|s') and pi(.|s) in one pass (same rows); z = mean + sigma eps. The weighted-prior start adds pi*
        # to the residual MLP's output: the head's gradient is the MLP's, so the backward below is unchanged
        pi_acts = fastmlp.forward(self.pi_layers, torch.cat([b["next_obs"], b["obs"]]) / self.pi_scale)
        out = pi_acts[-1] + torch.cat(star, -1) if self.weighted_prior_start else pi_acts[-1]
        mean, log_std, in_range = gaussian_head(out, self.policy.min_log_std)
        std, eps = log_std.exp(), torch.randn_like(mean)
        z = mean + std * eps
        div = divergence(mean, log_std, *priors, self.regularizer, star)  # D(s') and D(s) of pi
        # critic: y = R + gamma (1 - done) (min_j Qtarget_j(s', z') - alpha D(s'));  0.5 sum_j E[(Q_j - y)^2]
        y = skill_critic_target(b["reward"], b["done"], self.critic_target(b["next_obs"], z[:B]), div[:B],
                                alpha, self.gamma)
        # the critic at (s, z) and at (s, z ~ pi(.|s)) in one pass: rows :B for its loss, rows B: for the actor's
        q_acts = fastmlp.forward(critic.layers, critic.inputs(torch.cat([b["obs"], b["obs"]]),
                                                              torch.cat([b["z"], z[B:]])))
        q, q_pi = q_acts[-1].squeeze(-1).split(B, -1)
        q_loss = critic_loss(q, y)
        # actor: E[alpha D(s) - min_j Q_j(s, z)], z ~ pi(.|s);  alpha: -log_alpha E[D(s) (- c(s)) - delta]
        q_pi_min, j_min = q_pi.min(0)
        pi_loss = actor_loss(q_pi_min, div[B:], alpha)

        # ---- gradients ----
        # one pass back through the critic: dL/dQ_j = (Q_j - y) / B to its weights (rows :B), and the
        # actor's dL/dQ_j = -1/B at the smaller critic to z (rows B:, the z columns of its input)
        g_q = torch.cat([q - y, min_critic_grad(j_min, critic.n_q, -1.0)], -1) / B
        q_grads, g_z = fastmlp.backward(critic.layers, q_acts, g_q.unsqueeze(-1), param_rows=slice(None, B),
                                        input_rows=slice(B, None), input_cols=slice(critic.obs_dim, None))
        g_z = g_z.sum(0)
        # actor: z = mean + sigma eps, so dz/dmean = 1, dz/dlog_std = sigma eps; and for either regulariser
        #   dD/dmean = (mean - mu*) / sigma*^2,  dD/dlog_std = sigma^2 / sigma*^2 - 1   (pi* = N(mu*, sigma*^2))
        star_mean, star_log_std = star[0][B:], star[1][B:]
        mean, std, eps, in_range = mean[B:], std[B:], eps[B:], in_range[B:]
        star_precision = (-2 * star_log_std).exp()
        g_mean = g_z + alpha / B * (mean - star_mean) * star_precision
        g_log_std = (g_z * std * eps + alpha / B * (std ** 2 * star_precision - 1)) * in_range
        pi_grads, _ = fastmlp.backward(self.pi_layers, [h[B:] for h in pi_acts], torch.cat([g_mean, g_log_std], -1))
        set_grads(critic.layers, q_grads)
        set_grads(self.pi_layers, pi_grads)
        floor = prior_floor(*(p[B:] for p in priors), star=(star_mean, star_log_std))
        tuned = div[B:] - floor if self.tune_above_floor else div[B:]  # what alpha holds at delta
        self.log_alpha.grad = self.target_divergence - tuned.mean()  # -(E[D(s) (- c(s))] - delta)

        adam_step(self.optimizer)
        if self.log_max_alpha < math.inf:  # alpha <= max_alpha (projected step)
            self.log_alpha.clamp_(max=self.log_max_alpha)
        polyak_update(self.critic_target, critic, self.tau)
        return {"critic_loss": q_loss, "q": q.mean(), "actor_loss": pi_loss, "alpha": alpha,
                "divergence": div[B:].mean(), "floor": floor.mean()}

    def state_dict(self):
        return {"policy": self.policy.state_dict(), "critic": self.critic.state_dict(),
                "critic_target": self.critic_target.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, s):
        self.policy.load_state_dict(s["policy"])
        self.critic.load_state_dict(s["critic"])
        self.critic_target.load_state_dict(s["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(s["log_alpha"])
        self.optimizer.load_state_dict(s["optimizer"])


class FlatSAC:
    """Standard SAC on the env's action with automatic entropy tuning (target entropy -|A|)."""

    def __init__(self, actor, obs_dim, act_dim, critic_hidden, in_scale, gamma, tau, critic_lr, actor_lr,
                 alpha_lr, init_alpha, target_entropy):
        self.actor = actor
        self.pi_layers, self.pi_scale = mlp_layers(actor.net.net), actor.net.in_scale
        self.critic = TwinQ(obs_dim, act_dim, critic_hidden, in_scale)
        self.critic_target = make_target(self.critic)
        self.log_alpha = torch.tensor(math.log(init_alpha), requires_grad=True)
        self.optimizer = make_optimizer(self.critic, actor, self.log_alpha, critic_lr, actor_lr, alpha_lr)
        self.gamma, self.tau, self.target_entropy = gamma, tau, target_entropy

    @staticmethod
    def buffer_fields(obs_dim, act_dim):
        return {"obs": (obs_dim,), "act": (act_dim,), "reward": (), "next_obs": (obs_dim,), "done": ()}

    @torch.no_grad()
    def update(self, b):
        B, critic, alpha = len(b["reward"]), self.critic, self.log_alpha.exp()
        # ---- losses ----
        # pi(.|s') and pi(.|s) in one pass: rows :B are s', rows B: are s; a = tanh(u), u = mean + sigma eps
        pi_acts = fastmlp.forward(self.pi_layers, torch.cat([b["next_obs"], b["obs"]]) / self.pi_scale)
        mean, log_std, in_range = gaussian_head(pi_acts[-1], LOG_STD_MIN)
        std, eps = log_std.exp(), torch.randn_like(mean)
        u = mean + std * eps
        a, log_prob = torch.tanh(u), squashed_log_prob(u, mean, log_std)
        # critic: y = r + gamma (1 - done) (min_j Qtarget_j(s', a') - alpha log pi(a'|s'));  0.5 sum_j E[(Q_j - y)^2]
        y = flat_critic_target(b["reward"], b["done"], self.critic_target(b["next_obs"], a[:B]), log_prob[:B],
                               alpha, self.gamma)
        # the critic at (s, a) and at (s, a ~ pi(.|s)) in one pass: rows :B for its loss, rows B: for the actor's
        q_acts = fastmlp.forward(critic.layers, critic.inputs(torch.cat([b["obs"], b["obs"]]),
                                                              torch.cat([b["act"], a[B:]])))
        q, q_pi = q_acts[-1].squeeze(-1).split(B, -1)
        q_loss = critic_loss(q, y)
        # actor: E[alpha log pi(a|s) - min_j Q_j(s, a)];  alpha: -log_alpha E[log pi(a|s) + target entropy]
        q_pi_min, j_min = q_pi.min(0)
        pi_loss = actor_loss(q_pi_min, log_prob[B:], alpha)

        # ---- gradients ----
        # one pass back through the critic: dL/dQ_j = (Q_j - y) / B to its weights (rows :B), and the
        # actor's dL/dQ_j = -1/B at the smaller critic to a (rows B:, the action columns of its input)
        g_q = torch.cat([q - y, min_critic_grad(j_min, critic.n_q, -1.0)], -1) / B
        q_grads, g_a = fastmlp.backward(critic.layers, q_acts, g_q.unsqueeze(-1), param_rows=slice(None, B),
                                        input_rows=slice(B, None), input_cols=slice(critic.obs_dim, None))
        # actor: da/du = 1 - a^2, du/dmean = 1, du/dlog_std = sigma eps; and
        #   log pi = -sum(eps^2/2 + log_std + log(2 pi)/2) - sum log(1 - tanh(u)^2) with eps fixed, so
        #   dlog pi/du = 2 tanh(u),  dlog pi/dlog_std = -1 besides the path through u
        a, std, eps, in_range = a[B:], std[B:], eps[B:], in_range[B:]
        g_u = g_a.sum(0) * (1 - a ** 2) + alpha / B * 2 * a
        g_log_std = (g_u * std * eps - alpha / B) * in_range
        pi_grads, _ = fastmlp.backward(self.pi_layers, [h[B:] for h in pi_acts], torch.cat([g_u, g_log_std], -1))
        set_grads(critic.layers, q_grads)
        set_grads(self.pi_layers, pi_grads)
        entropy = -log_prob[B:].mean()
        self.log_alpha.grad = entropy - self.target_entropy  # -(E[log pi] + target entropy)

        adam_step(self.optimizer)
        polyak_update(self.critic_target, critic, self.tau)
        return {"critic_loss": q_loss, "q": q.mean(), "actor_loss": pi_loss, "alpha": alpha, "entropy": entropy}

    state_dict = SkillSAC.state_dict
    load_state_dict = SkillSAC.load_state_dict

    @property
    def policy(self):
        return self.actor
