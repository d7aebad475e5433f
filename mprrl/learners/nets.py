"""The networks every stage shares, and the Gaussian math they use.

Skill prior p_i(z|s) and the high-level policy pi(z|s) are both `GaussianMLP` (a diagonal Gaussian
over z); the flat SAC actor and the BC policy are both `SquashedGaussianActor` (tanh-squashed
Gaussian over the 8-d action), so bc_sac starts its actor from the BC weights unchanged.
"""
import math

import torch
import torch.nn as nn


LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
LOG_2PI = math.log(2 * math.pi)


def mlp(in_dim, out_dim, hidden, act=nn.ReLU):
    """Linear-act-...-Linear with the given hidden sizes."""
    layers, d = [], in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), act()]
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


# ----------------------------------------------------------------------------------------------
# Diagonal Gaussian math (tested against torch.distributions)
# ----------------------------------------------------------------------------------------------
def gaussian_kl(mean_p, log_std_p, mean_q, log_std_q):
    """KL(N(mean_p, std_p^2) || N(mean_q, std_q^2)), summed over the last dimension."""
    var_p, var_q = (2 * log_std_p).exp(), (2 * log_std_q).exp()
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(-1)


def product_prior(prior_mean, prior_log_std, w):
    """pi* = N(mu*, sigma*^2) prop. to prod_i p_i^{w_i}, per latent dimension -> (mean, log_std) [B, nz]:
    1/sigma*^2 = sum_i w_i / sigma_i^2,  mu* = sigma*^2 sum_i w_i mu_i / sigma_i^2 (priors [B, m, nz], w [B, m]).
    With weights summing to 1 it is the minimiser of sum_i w_i KL(pi || p_i) over Gaussians pi, and its log std
    lies between the priors' (the precision is a weighted mean of theirs)."""
    if prior_mean.shape[-2] == 1:  # m = 1 (w = 1): pi* is the prior itself, exactly (so c = 0 exactly)
        return prior_mean[..., 0, :], prior_log_std[..., 0, :]
    precision = w.unsqueeze(-1) * (-2 * prior_log_std).exp()  # w_i / sigma_i^2 (0 where w_i = 0)
    total = precision.sum(-2)
    return (precision * prior_mean).sum(-2) / total, -0.5 * total.log()


def gaussian_nll(x, mean, log_std):
    """-log N(x; mean, std^2), summed over the last dimension."""
    return (0.5 * ((x - mean) / log_std.exp()) ** 2 + log_std + 0.5 * LOG_2PI).sum(-1)


class Scaled(nn.Module):
    """Divide the input by a fixed per-feature scale (physical units -> O(1)), then apply `net`."""

    def __init__(self, net, in_scale=None, in_dim=None):
        super().__init__()
        scale = torch.ones(in_dim) if in_scale is None else torch.as_tensor(in_scale, dtype=torch.float32)
        self.register_buffer("in_scale", scale.clone())
        self.net = net

    def forward(self, x):
        return self.net(x / self.in_scale)


class GaussianMLP(nn.Module):
    """x -> (mean, log_std) of a diagonal Gaussian; log_std clamped to [LOG_STD_MIN, LOG_STD_MAX].

    `in_scale` (e.g. env.OBS_SCALE) divides the input first, so callers pass raw observations.
    """

    def __init__(self, in_dim, out_dim, hidden, in_scale=None, min_log_std=LOG_STD_MIN):
        super().__init__()
        self.in_dim, self.out_dim, self.hidden = in_dim, out_dim, list(hidden)
        self.min_log_std = float(min_log_std)  # skill priors use a higher floor (skills.prior_min_log_std)
        self.net = Scaled(mlp(in_dim, 2 * out_dim, hidden), in_scale, in_dim)

    def forward(self, x):
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return mean, log_std.clamp(self.min_log_std, LOG_STD_MAX)

    def sample(self, x):
        """A reparameterised sample, with the mean and log_std it came from."""
        mean, log_std = self(x)
        return mean + log_std.exp() * torch.randn_like(mean), mean, log_std


class WeightedPriorPolicy(nn.Module):
    """pi(z|s) that starts at the weighted prior (the _wps methods; beyond the paper): the w-weighted product
    pi*(.|s) of the priors at s (product_prior) plus a residual MLP r(s) = (r_mean, r_log_std),
        mean = mu*(s) + r_mean(s),   log_std = clamp(log sigma*(s) + r_log_std(s), min_log_std, LOG_STD_MAX).
    r's last layer starts at zero, so pi = pi* exactly at the start (the clamp is inactive there: sigma* lies
    between the priors' stds): SPiRL's prior-initialised policy, for m priors and their weights. The caller
    passes the priors' Gaussians and the weights at s (stage 04 stores them with every transition).
    The clamp is the pooled-start policy's (rl.policy_min_log_std), on the sum: both starts have the same range.
    """

    def __init__(self, in_dim, out_dim, hidden, in_scale=None, min_log_std=LOG_STD_MIN):
        super().__init__()
        self.in_dim, self.out_dim, self.hidden = in_dim, out_dim, list(hidden)
        self.min_log_std = float(min_log_std)
        self.net = Scaled(mlp(in_dim, 2 * out_dim, hidden), in_scale, in_dim)  # the residual r(s)
        nn.init.zeros_(self.net.net[-1].weight)
        nn.init.zeros_(self.net.net[-1].bias)

    def forward(self, x, prior_mean, prior_log_std, w):
        """x [B, in_dim], priors [B, m, nz], w [B, m] -> (mean, log_std) [B, nz]."""
        star_mean, star_log_std = product_prior(prior_mean, prior_log_std, w)
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return star_mean + mean, (star_log_std + log_std).clamp(self.min_log_std, LOG_STD_MAX)

    def sample(self, x, prior_mean, prior_log_std, w):
        """A reparameterised sample, with the mean and log_std it came from."""
        mean, log_std = self(x, prior_mean, prior_log_std, w)
        return mean + log_std.exp() * torch.randn_like(mean), mean, log_std


class SquashedGaussianActor(nn.Module):
    """obs -> a = tanh(u), u ~ N(mean, std^2): actions in (-1, 1), as SAC (Haarnoja et al. 2018)."""

    def __init__(self, obs_dim, act_dim, hidden, in_scale=None):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, list(hidden)
        self.net = Scaled(mlp(obs_dim, 2 * act_dim, hidden), in_scale, obs_dim)

    def forward(self, obs):
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs):
        """(action, log_prob) with the tanh change of variables; reparameterised."""
        mean, log_std = self(obs)
        u = mean + log_std.exp() * torch.randn_like(mean)
        return torch.tanh(u), squashed_log_prob(u, mean, log_std)

    def act(self, obs):
        """The deterministic action tanh(mean), for evaluation."""
        return torch.tanh(self(obs)[0])


def squashed_log_prob(u, mean, log_std):
    """log-density of a = tanh(u) where u ~ N(mean, std^2), summed over the action dimension."""
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), the numerically stable form.
    log_det = 2 * (math.log(2) - u - nn.functional.softplus(-2 * u))
    return -gaussian_nll(u, mean, log_std) - log_det.sum(-1)


def gaussian_entropy(log_std):
    """Entropy of a diagonal Gaussian, summed over the last dimension."""
    return (log_std + 0.5 * (1 + LOG_2PI)).sum(-1)


# ----------------------------------------------------------------------------------------------
# Skill model (SPiRL, Pertsch et al. 2020): VAE over H-step action sequences + skill priors p_i(z|s)
# ----------------------------------------------------------------------------------------------
class SkillVAE(nn.Module):
    """q(z | a_t..a_{t+H-1}) and a decoder into actions in [-1, 1]: open loop z -> a_t..a_{t+H-1}, or (obs_dim > 0)
    closed loop (s_t, z) -> a_t at every step, as SPiRL's ClSPiRLMdl, whose encoder then also reads the
    window's observations, q(z | a_t.., s_t..) (skills.decoder).

    MLPs on the flattened H-step sequence (an open choice; SPiRL uses LSTMs): H is fixed and small
    (10 x 8 = 80 numbers), so an MLP fits it as well and is several times faster on a CPU. Observations
    are divided by obs_scale (the domain's fixed physical scales) first.
    """

    def __init__(self, horizon, act_dim, latent_dim, hidden, obs_dim=0, obs_scale=None):
        super().__init__()
        self.horizon, self.act_dim, self.latent_dim, self.hidden = horizon, act_dim, latent_dim, list(hidden)
        self.obs_dim, self.closed_loop = obs_dim, obs_dim > 0
        self.encoder = mlp(horizon * (act_dim + obs_dim), 2 * latent_dim, hidden)
        if self.closed_loop:
            self.decoder = mlp(obs_dim + latent_dim, act_dim, hidden)
            scale = torch.ones(obs_dim) if obs_scale is None else torch.as_tensor(obs_scale, dtype=torch.float32)
            self.register_buffer("obs_scale", scale.clone())
        else:  # no obs_scale buffer: open-loop models keep the state_dict they always had
            self.decoder = mlp(latent_dim, horizon * act_dim, hidden)

    def encode(self, actions, states=None):
        """actions [B, H, act_dim] (closed loop: and states [B, H, obs_dim]) -> (mean, log_std) of q(z | ...),
        each [B, latent_dim]."""
        x = torch.cat([actions, states / self.obs_scale], -1) if self.closed_loop else actions
        mean, log_std = self.encoder(x.flatten(-2)).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def decode(self, z, states=None):
        """z [B, latent_dim] -> actions [B, H, act_dim] (tanh output). Closed loop: the action at each of
        states [B, H, obs_dim] (or at one state [B, obs_dim] -> [B, act_dim]); open loop ignores states."""
        if not self.closed_loop:
            return torch.tanh(self.decoder(z)).unflatten(-1, (self.horizon, self.act_dim))
        if states.dim() == 3:
            z = z[:, None].expand(-1, states.shape[1], -1)
        return torch.tanh(self.decoder(torch.cat([states / self.obs_scale, z], -1)))


def skill_policy(vae, z):
    """(obs, k) -> the k-th action (numpy) of skill z [1, latent_dim]: open loop the k-th of the H actions
    decoded at once, closed loop the decoder at this observation. Call it under torch.no_grad()."""
    if not vae.closed_loop:
        actions = vae.decode(z)[0].numpy()
        return lambda obs, k: actions[k]
    return lambda obs, k: vae.decode(z, torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


def vae_loss(vae, actions, beta, states=None):
    """SPiRL's objective: reconstruction MSE + beta * KL(q(z|a) || N(0, I)).

    As SPiRL's code does, both terms are means: the MSE over batch, steps and action entries, the
    KL over batch and latent dimensions (so beta = 5e-4 has SPiRL's meaning). Returns
    (loss, rec_mse, kl) with kl in nats summed over the latent dimensions (batch mean), for logs.
    """
    mean, log_std = vae.encode(actions, states)
    z = mean + log_std.exp() * torch.randn_like(mean)
    rec_mse = ((vae.decode(z, states) - actions) ** 2).mean()
    zeros = torch.zeros_like(mean)
    kl = gaussian_kl(mean, log_std, zeros, zeros).mean()
    return rec_mse + beta * kl / vae.latent_dim, rec_mse, kl


def prior_loss(prior, obs, q_mean, q_log_std):
    """E_{z ~ q}[-log p(z | s)] in closed form (= KL(q || p) + H(q)); q is detached, as in SPiRL,
    so the prior does not shape the embedding. Batch mean, nats."""
    p_mean, p_log_std = prior(obs)
    q_mean, q_log_std = q_mean.detach(), q_log_std.detach()
    return (gaussian_kl(q_mean, q_log_std, p_mean, p_log_std) + gaussian_entropy(q_log_std)).mean()


# ----------------------------------------------------------------------------------------------
# Task discriminator D(s_t, a_t, s_{t+1}) -> logits over the m prior tasks
# ----------------------------------------------------------------------------------------------
class Discriminator(nn.Module):
    """Logits over the m prior tasks from one transition.

    Input features: s / in_scale, a, and (s' - s) / delta_scale. The change s' - s carries the
    dynamics (how the peg moved under this action and contact), which is what differs between
    shapes; it is orders of magnitude smaller than s, so it gets its own scale (stage 03 sets it to
    the per-feature std of s' - s on the training transitions). Both scales are buffers (saved).
    """

    def __init__(self, obs_dim, act_dim, num_tasks, hidden, in_scale=None, delta_scale=None):
        super().__init__()
        self.obs_dim, self.act_dim, self.num_tasks, self.hidden = obs_dim, act_dim, num_tasks, list(hidden)
        ones = torch.ones(obs_dim)
        self.register_buffer("in_scale", ones.clone() if in_scale is None
                             else torch.as_tensor(in_scale, dtype=torch.float32).clone())
        self.register_buffer("delta_scale", ones.clone() if delta_scale is None
                             else torch.as_tensor(delta_scale, dtype=torch.float32).clone())
        self.net = mlp(2 * obs_dim + act_dim, num_tasks, hidden)

    def forward(self, obs, act, next_obs):
        x = torch.cat([obs / self.in_scale, act, (next_obs - obs) / self.delta_scale], dim=-1)
        return self.net(x)


# ----------------------------------------------------------------------------------------------
# Saving and loading: constructor kwargs + state_dict, so a loader needs no config
# ----------------------------------------------------------------------------------------------
def packed(net):
    """{'kwargs', 'state_dict'} of one of the networks above (buffers such as in_scale included)."""
    if isinstance(net, SkillVAE):
        kwargs = dict(horizon=net.horizon, act_dim=net.act_dim, latent_dim=net.latent_dim, hidden=net.hidden)
        if net.closed_loop:  # open-loop blobs stay as they were
            kwargs.update(obs_dim=net.obs_dim)
    elif isinstance(net, GaussianMLP):
        kwargs = dict(in_dim=net.in_dim, out_dim=net.out_dim, hidden=net.hidden, min_log_std=net.min_log_std)
    elif isinstance(net, SquashedGaussianActor):
        kwargs = dict(obs_dim=net.obs_dim, act_dim=net.act_dim, hidden=net.hidden)
    elif isinstance(net, Discriminator):
        kwargs = dict(obs_dim=net.obs_dim, act_dim=net.act_dim, num_tasks=net.num_tasks, hidden=net.hidden)
    else:
        raise TypeError(f"cannot pack {type(net).__name__}")
    return {"kwargs": kwargs, "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()}}


def unpacked(cls, blob):
    net = cls(**blob["kwargs"])
    net.load_state_dict(blob["state_dict"])
    return net


def frozen(net):
    """Eval mode, no gradients: stage 04 uses the skill model and discriminator as fixed functions."""
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def skill_model_blob(vae, priors, prior_shapes):
    """What stage 02 saves as skill_model.pt: priors = {name: GaussianMLP}."""
    return {"vae": packed(vae), "priors": {name: packed(p) for name, p in priors.items()},
            "prior_shapes": list(prior_shapes), "horizon": vae.horizon, "latent_dim": vae.latent_dim}


def skill_model_from(blob):
    """skill_model.pt's contents -> dict(vae=SkillVAE, priors={name: GaussianMLP}, prior_shapes, horizon,
    latent_dim). For a case, priors has each prior task and "pooled"; for an oracle, its task.
    Networks are frozen (eval mode, requires_grad False)."""
    return dict(vae=frozen(unpacked(SkillVAE, blob["vae"])),
                priors={name: frozen(unpacked(GaussianMLP, b)) for name, b in blob["priors"].items()},
                prior_shapes=list(blob["prior_shapes"]), horizon=blob["horizon"], latent_dim=blob["latent_dim"])


def bc_policy_from(blob):
    """bc_policy.pt's contents -> SquashedGaussianActor (trainable, train mode: bc_sac fine-tunes it)."""
    return unpacked(SquashedGaussianActor, blob["actor"])


def discriminator_from(blob):
    """discriminator.pt's contents -> (Discriminator (frozen), prior_shapes): logits column i is prior_shapes[i]."""
    return frozen(unpacked(Discriminator, blob["discriminator"])), list(blob["prior_shapes"])
