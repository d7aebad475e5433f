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

    def __init__(self, in_dim, out_dim, hidden, in_scale=None):
        super().__init__()
        self.in_dim, self.out_dim, self.hidden = in_dim, out_dim, list(hidden)
        self.net = Scaled(mlp(in_dim, 2 * out_dim, hidden), in_scale, in_dim)

    def forward(self, x):
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, x):
        """A reparameterised sample, with the mean and log_std it came from."""
        mean, log_std = self(x)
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
