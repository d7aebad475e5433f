"""mprrl/learners/sac.py: the regularisers (pi*, c and the identity against torch.distributions), losses by
hand on tiny tensors, the replay buffer, the batched twin critic against separate MLPs, Polyak, and
the fast update (hand-written backward, mprrl/learners/fastmlp.py) against a plain reference written here:
autograd through nn.Linear layers with the textbook losses, three separate Adam steps."""
import copy
import math

import pytest
import torch
from torch.distributions import Independent, Normal, TanhTransform, kl_divergence

from mprrl.learners import fastmlp, nets, sac


def normal(mean, log_std):
    return Independent(Normal(mean, log_std.exp()), 1)


def random_priors(B, m, nz, g, onehot=False):
    p_mean, p_log_std = torch.randn(B, m, nz, generator=g), 0.5 * torch.randn(B, m, nz, generator=g)
    w = torch.softmax(2 * torch.randn(B, m, generator=g), -1)
    if onehot:  # hard-max weights: exact zeros
        w = torch.nn.functional.one_hot(w.argmax(-1), m).float()
    return p_mean, p_log_std, w


# ---- the regularisers ----
def test_weighted_kl_is_weighted_sum_of_torch_kl_divergences():
    g = torch.Generator().manual_seed(0)
    B, m, nz = 5, 3, 4
    mean, log_std = torch.randn(B, nz, generator=g), 0.3 * torch.randn(B, nz, generator=g)
    p_mean, p_log_std, w = random_priors(B, m, nz, g)
    kls = sac.prior_kls(mean, log_std, p_mean, p_log_std)
    assert kls.shape == (B, m)
    ref = sum(w[:, i] * kl_divergence(normal(mean, log_std), normal(p_mean[:, i], p_log_std[:, i])) for i in range(m))
    torch.testing.assert_close(sac.weighted_kl(kls, w), ref)
    torch.testing.assert_close(sac.divergence(mean, log_std, p_mean, p_log_std, w, "weighted_kl"), ref)
    # one-hot weights pick one prior's KL
    onehot = torch.zeros(B, m)
    onehot[:, 1] = 1
    torch.testing.assert_close(sac.weighted_kl(kls, onehot),
                               kl_divergence(normal(mean, log_std), normal(p_mean[:, 1], p_log_std[:, 1])))


@pytest.mark.parametrize("onehot", [False, True])
def test_product_prior_is_the_normalised_product_of_the_weighted_priors(onehot):
    """log pi*(x) - sum_i w_i log p_i(x) is the same constant for every x (pi* prop. to prod p_i^w_i)."""
    g = torch.Generator().manual_seed(1)
    B, m, nz = 4, 3, 2
    p_mean, p_log_std, w = random_priors(B, m, nz, g, onehot)
    star_mean, star_log_std = sac.product_prior(p_mean, p_log_std, w)
    assert star_mean.shape == star_log_std.shape == (B, nz)
    x = 3 * torch.randn(50, B, nz, generator=g, dtype=torch.float64)
    log_star = Normal(star_mean.double(), star_log_std.double().exp()).log_prob(x)  # per dimension
    log_prod = sum(w[:, i, None].double() * Normal(p_mean[:, i].double(), p_log_std[:, i].double().exp()).log_prob(x)
                   for i in range(m))
    diff = log_star - log_prod  # [50, B, nz]: constant over the 50 points
    torch.testing.assert_close(diff, diff[:1].expand_as(diff), atol=1e-4, rtol=0)
    if onehot:  # pi* is the chosen prior
        chosen = w.argmax(-1)
        torch.testing.assert_close(star_mean, p_mean[torch.arange(B), chosen])
        torch.testing.assert_close(star_log_std, p_log_std[torch.arange(B), chosen])


@pytest.mark.parametrize("onehot", [False, True])
def test_weighted_kl_is_kl_to_product_prior_plus_floor(onehot):
    """sum_i w_i KL(pi || p_i) = KL(pi || pi*) + c for random pi, c = sum_i w_i KL(pi* || p_i) >= 0 (torch KLs)."""
    g = torch.Generator().manual_seed(2)
    B, m, nz = 6, 3, 4
    p_mean, p_log_std, w = random_priors(B, m, nz, g, onehot)
    star = normal(*sac.product_prior(p_mean, p_log_std, w))
    c = sum(w[:, i] * kl_divergence(star, normal(p_mean[:, i], p_log_std[:, i])) for i in range(m))
    torch.testing.assert_close(sac.prior_floor(p_mean, p_log_std, w), c)
    assert (c >= 0).all() and (c > 0.1).any() != onehot  # one-hot: c = 0
    for _ in range(5):  # the difference does not depend on pi
        pi = normal(2 * torch.randn(B, nz, generator=g), torch.randn(B, nz, generator=g))
        weighted = sum(w[:, i] * kl_divergence(pi, normal(p_mean[:, i], p_log_std[:, i])) for i in range(m))
        torch.testing.assert_close(weighted, kl_divergence(pi, star) + c, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(sac.divergence(pi.mean, pi.stddev.log(), p_mean, p_log_std, w, "product_prior"),
                                   kl_divergence(pi, star))


def test_the_product_prior_minimises_the_weighted_kl():
    """pi* = argmin over Gaussians q of sum_i w_i KL(q || p_i) (weights summing to 1), by torch.distributions' KL:
    an optimiser from a random start ends at pi*, and no small perturbation of pi* lowers the sum."""
    g = torch.Generator().manual_seed(5)
    B, m, nz = 4, 3, 2
    p_mean, p_log_std, w = (x.double() for x in random_priors(B, m, nz, g))
    priors = [normal(p_mean[:, i], p_log_std[:, i]) for i in range(m)]
    objective = lambda mean, log_std: sum(w[:, i] * kl_divergence(normal(mean, log_std), priors[i]) for i in range(m))
    star_mean, star_log_std = sac.product_prior(p_mean, p_log_std, w)
    mean, log_std = (torch.randn(B, nz, generator=g, dtype=torch.float64).requires_grad_(True) for _ in range(2))
    opt = torch.optim.LBFGS([mean, log_std], max_iter=500, tolerance_grad=1e-12, tolerance_change=1e-14)

    def closure():
        opt.zero_grad()
        loss = objective(mean, log_std).sum()
        loss.backward()
        return loss
    opt.step(closure)
    torch.testing.assert_close(mean.detach(), star_mean, atol=1e-6, rtol=0)
    torch.testing.assert_close(log_std.detach(), star_log_std, atol=1e-6, rtol=0)
    at_star = objective(star_mean, star_log_std)
    for _ in range(20):
        d_mean, d_log_std = (1e-2 * torch.randn(B, nz, generator=g, dtype=torch.float64) for _ in range(2))
        assert (objective(star_mean + d_mean, star_log_std + d_log_std) > at_star).all()


def reference_product(p_mean, p_log_std, w):
    """The normalised product of N(mu_i, sigma_i^2)^{w_i}, written out in float64: precision sum_i w_i / sigma_i^2,
    mean the precision-weighted mean of the mu_i."""
    precision = w.double()[..., None] / p_log_std.double().exp() ** 2
    return (precision * p_mean.double()).sum(-2) / precision.sum(-2), -0.5 * torch.log(precision.sum(-2))


def test_weighted_prior_policy_starts_at_the_product_prior():
    """At zero residual (its initialisation) the policy's mean, log std and the log-density of its samples are those
    of the float64 product prior; a residual adds to mean and log std, clamped to [min_log_std, LOG_STD_MAX]."""
    g = torch.Generator().manual_seed(6)
    torch.manual_seed(0)
    policy = nets.WeightedPriorPolicy(OBS, NZ, HIDDEN, in_scale=SCALE, min_log_std=-10.0)
    obs = torch.randn(B, OBS, generator=g)
    p_mean, p_log_std, w = random_priors(B, 3, NZ, g)
    p_log_std = p_log_std.clamp(-2.0, 2.0)  # stage 02's priors: log std in [prior_min_log_std, LOG_STD_MAX]
    ref_mean, ref_log_std = reference_product(p_mean, p_log_std, w)
    mean, log_std = policy(obs, p_mean, p_log_std, w)
    torch.testing.assert_close(mean.double(), ref_mean, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(log_std.double(), ref_log_std, atol=1e-6, rtol=1e-6)
    torch.manual_seed(1)
    z, mean_z, log_std_z = policy.sample(obs, p_mean, p_log_std, w)
    assert torch.equal(mean_z, mean) and torch.equal(log_std_z, log_std) and not torch.equal(z, mean)
    log_prob = Independent(Normal(mean, log_std.exp()), 1).log_prob(z)
    ref_log_prob = Independent(Normal(ref_mean, ref_log_std.exp()), 1).log_prob(z.double())
    torch.testing.assert_close(log_prob.double(), ref_log_prob, atol=1e-4, rtol=1e-6)
    # a residual (as after training): its output is added, the log std clamped
    last = policy.net.net[-1]
    with torch.no_grad():
        last.weight.normal_(0, 0.1)
        last.bias[NZ] = 20.0  # one log std far above LOG_STD_MAX
    r_mean, r_log_std = policy.net(obs).chunk(2, -1)
    mean, log_std = policy(obs, p_mean, p_log_std, w)
    torch.testing.assert_close(mean.double(), ref_mean + r_mean.double(), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(log_std.double(), (ref_log_std + r_log_std.double()).clamp(-10.0, nets.LOG_STD_MAX),
                               atol=1e-5, rtol=1e-5)
    assert (log_std[:, 0] == nets.LOG_STD_MAX).all()


def test_both_regularisers_have_the_same_policy_gradient():
    g = torch.Generator().manual_seed(3)
    B, m, nz, obs_dim = 8, 3, 4, 5
    torch.manual_seed(0)
    policy = nets.GaussianMLP(obs_dim, nz, [16])
    obs = torch.randn(B, obs_dim, generator=g)
    p_mean, p_log_std, w = random_priors(B, m, nz, g)
    grads = {}
    for reg in sac.REGULARIZERS:
        d = sac.divergence(*policy(obs), p_mean, p_log_std, w, reg).mean()
        grads[reg] = torch.autograd.grad(d, list(policy.parameters()))
    for a, b in zip(*grads.values()):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_with_one_prior_both_regularisers_are_spirls_kl():
    g = torch.Generator().manual_seed(4)
    B, nz = 6, 4
    mean, log_std = torch.randn(B, nz, generator=g), 0.3 * torch.randn(B, nz, generator=g)
    p_mean, p_log_std, _ = random_priors(B, 1, nz, g)
    w = torch.ones(B, 1)
    spirl = kl_divergence(normal(mean, log_std), normal(p_mean[:, 0], p_log_std[:, 0]))
    for reg in sac.REGULARIZERS:
        torch.testing.assert_close(sac.divergence(mean, log_std, p_mean, p_log_std, w, reg), spirl)
    assert torch.equal(sac.prior_floor(p_mean, p_log_std, w), torch.zeros(B))


# ---- losses by hand ----
def test_skill_critic_target_by_hand():
    reward = torch.tensor([1.0, -2.0])
    done = torch.tensor([0.0, 1.0])
    q_next = torch.tensor([[3.0, 5.0], [4.0, 2.0]])  # [n_q, B]: min over critics = [3, 2]
    div_next = torch.tensor([2.0, 7.0])
    y = sac.skill_critic_target(reward, done, q_next, div_next, alpha=0.5, gamma=0.9)
    # sample 0: 1 + 0.9 * (3 - 0.5 * 2) = 2.8; sample 1 is terminal: -2
    torch.testing.assert_close(y, torch.tensor([2.8, -2.0]))


def test_flat_critic_target_by_hand():
    y = sac.flat_critic_target(torch.tensor([0.5]), torch.tensor([0.0]), torch.tensor([[1.0], [2.0]]),
                               torch.tensor([-3.0]), alpha=0.2, gamma=0.99)
    torch.testing.assert_close(y, torch.tensor([0.5 + 0.99 * (1.0 + 0.2 * 3.0)]))


def test_critic_loss_by_hand():
    q = torch.tensor([[1.0, 2.0], [0.0, 4.0]])
    y = torch.tensor([2.0, 2.0])
    # critic 1: errors (-1, 0) -> mse 0.5; critic 2: (-2, 2) -> mse 4; 0.5 * (0.5 + 4)
    torch.testing.assert_close(sac.critic_loss(q, y), torch.tensor(2.25))


def test_actor_loss_and_min_critic_grad_by_hand():
    q_pi = torch.tensor([[1.0, 6.0], [2.0, 4.0]])  # min = [1, 4] at critics [0, 1]
    q_min, j = q_pi.min(0)
    # mean(0.1 * [3, 1] - [1, 4]) = mean([-0.7, -3.9]) = -2.3
    torch.testing.assert_close(sac.actor_loss(q_min, torch.tensor([3.0, 1.0]), 0.1), torch.tensor(-2.3))
    torch.testing.assert_close(sac.min_critic_grad(j, 2, -0.5), torch.tensor([[-0.5, 0.0], [0.0, -0.5]]))


# ---- replay buffer ----
def test_replay_buffer_returns_the_weights_stored_with_each_transition():
    torch.manual_seed(0)
    fields = {"obs": (2,), "w": (3,), "next_w": (3,), "reward": (), "prior_mean": (3, 2)}
    buf = sac.ReplayBuffer(6, fields)
    def weights_of(i):  # distinct, row-normalised weights per transition id
        w = torch.tensor([i + 1.0, 2 * i + 1.0, 1.0])
        return w / w.sum()
    for i in range(9):  # wraps around: ids 3..8 remain
        buf.add(obs=[i, -i], w=weights_of(i), next_w=weights_of(i + 100), reward=float(i),
                prior_mean=torch.arange(6.0).view(3, 2) + 10 * i)
    assert len(buf) == 6
    batch = buf.sample(64)
    assert {k: tuple(v.shape) for k, v in batch.items()} == {k: (64, *s) for k, s in fields.items()}
    ids = batch["obs"][:, 0].long()
    assert set(ids.tolist()) <= set(range(3, 9)) and len(set(ids.tolist())) > 1
    for row, i in enumerate(ids.tolist()):
        torch.testing.assert_close(batch["w"][row], weights_of(i))
        torch.testing.assert_close(batch["next_w"][row], weights_of(i + 100))
        torch.testing.assert_close(batch["prior_mean"][row], torch.arange(6.0).view(3, 2) + 10 * i)
        assert batch["reward"][row].item() == i and batch["obs"][row, 1].item() == -i
    # a checkpoint round trip keeps contents and position; the layout is {field: [size, *shape]}
    state = buf.state_dict()
    assert {k: tuple(v.shape) for k, v in state["data"].items()} == {k: (6, *s) for k, s in fields.items()}
    other = sac.ReplayBuffer(6, fields)
    other.load_state_dict(state)
    assert (other.size, other.pos) == (buf.size, buf.pos)
    for k in buf.data:
        torch.testing.assert_close(other.data[k], buf.data[k])


# ---- batched twin critic ----
def test_twin_q_equals_two_separate_mlps():
    torch.manual_seed(0)
    obs_dim, act_dim, hidden = 5, 3, [16, 12]
    scale = torch.tensor([1.0, 2.0, 0.5, 4.0, 0.1])
    mlps = [nets.mlp(obs_dim + act_dim, 1, hidden) for _ in range(2)]
    twin = sac.TwinQ(obs_dim, act_dim, hidden, in_scale=scale).load_from_mlps(mlps)
    obs, act = torch.randn(7, obs_dim), torch.rand(7, act_dim)
    q = twin(obs, act)
    assert q.shape == (2, 7)
    for j in range(2):
        torch.testing.assert_close(q[j], mlps[j](torch.cat([obs / scale, act], -1)).squeeze(-1))


def test_twin_q_default_init_is_bounded_like_nn_linear():
    twin = sac.TwinQ(19, 8, [256, 256])
    for w in twin.weights:
        bound = 1 / math.sqrt(w.shape[-1])
        assert w.abs().max() <= bound and w.abs().max() > 0.9 * bound
    assert not torch.equal(twin.weights[1][0], twin.weights[1][1])  # the two critics differ


def test_polyak_update():
    torch.manual_seed(0)
    online = sac.TwinQ(3, 2, [4])
    target = sac.make_target(online)
    with torch.no_grad():
        for p in online.parameters():
            p.add_(1.0)
    before = [p.clone() for p in target.parameters()]
    sac.polyak_update(target, online, tau=0.25)
    for t, b, o in zip(target.parameters(), before, online.parameters()):
        torch.testing.assert_close(t, 0.75 * b + 0.25 * o)
        assert not t.requires_grad


def test_adam_step_is_fused_adams_step_bit_for_bit():
    torch.manual_seed(0)
    params = [torch.randn(5, 3), torch.randn(4), torch.tensor(0.3)]
    params = [p.requires_grad_(True) for p in params]
    copies = [p.detach().clone().requires_grad_(True) for p in params]
    groups = lambda ps: [{"params": ps[:2], "lr": 1e-2}, {"params": ps[2:], "lr": 3e-2}]
    reference, fast = torch.optim.Adam(groups(params), fused=True), torch.optim.Adam(groups(copies), fused=True)
    for _ in range(5):
        for p, c in zip(params, copies):
            p.grad = torch.randn_like(p)
            c.grad = p.grad.clone()
        reference.step()
        sac.adam_step(fast)
    for p, c in zip(params, copies):
        assert torch.equal(p, c)
    for a, b in zip(reference.state_dict()["state"].values(), fast.state_dict()["state"].values()):
        assert all(torch.equal(a[k], b[k]) for k in ("step", "exp_avg", "exp_avg_sq")) and a["step"] == 5


def test_the_fast_path_reads_the_networks_as_their_forward_does():
    """sac.gaussian_head + fastmlp.forward on the layers == GaussianMLP / SquashedGaussianActor.forward
    (a change to either network's output must reach the hand-written update, or this fails)."""
    torch.manual_seed(0)
    x = 3 * torch.randn(9, OBS)
    for net, low in [(nets.GaussianMLP(OBS, NZ, HIDDEN, in_scale=SCALE, min_log_std=-1.0), -1.0),
                     (nets.SquashedGaussianActor(OBS, ACT, HIDDEN, in_scale=SCALE), nets.LOG_STD_MIN)]:
        net = with_clamped_log_stds(net, low, nets.LOG_STD_MAX)
        mean, log_std, _ = sac.gaussian_head(fastmlp.forward(sac.mlp_layers(net.net.net), x / net.net.in_scale)[-1], low)
        ref_mean, ref_log_std = net(x)
        torch.testing.assert_close(mean, ref_mean)
        torch.testing.assert_close(log_std, ref_log_std)
        assert (log_std == low).any() and (log_std == nets.LOG_STD_MAX).any()
    # the weighted-prior start: pi* added to the residual MLP's output before the head (as SkillSAC.update does)
    priors = random_priors(9, 3, NZ, torch.Generator().manual_seed(8))
    net = with_clamped_log_stds(nets.WeightedPriorPolicy(OBS, NZ, HIDDEN, in_scale=SCALE, min_log_std=-1.0), -1.0, 2.0)
    out = fastmlp.forward(sac.mlp_layers(net.net.net), x / net.net.in_scale)[-1] + torch.cat(sac.product_prior(*priors), -1)
    mean, log_std, _ = sac.gaussian_head(out, -1.0)
    ref_mean, ref_log_std = net(x, *priors)
    assert torch.equal(mean, ref_mean) and torch.equal(log_std, ref_log_std)
    assert (log_std == -1.0).any() and (log_std == nets.LOG_STD_MAX).any()


# ---- the fast update against a plain reference ----
OBS, NZ, ACT, HIDDEN, B = 7, 4, 3, [32, 24], 64
GAMMA, TAU, LRS, DELTA, TARGET_ENTROPY = 0.9, 0.1, (1e-2, 2e-2, 3e-2), 1.5, -3.0
SCALE = torch.linspace(0.5, 2.0, OBS)


def mlps_of(twin):
    """The twin critic as two separate nn.Linear MLPs (independent of sac.TwinQ's forward)."""
    mlps = []
    for j in range(twin.n_q):
        net = nets.mlp(twin.weights[0].shape[-1], 1, [w.shape[1] for w in twin.weights[:-1]])
        with torch.no_grad():
            for lin, w, b in zip([m for m in net if isinstance(m, torch.nn.Linear)], twin.weights, twin.biases):
                lin.weight.copy_(w[j])
                lin.bias.copy_(b[j])
        mlps.append(net)
    return mlps


def with_clamped_log_stds(net, low, high):
    """Push two log-std outputs beyond the clamp (one below, one above): their gradient must be 0."""
    last = [m for m in net.modules() if isinstance(m, torch.nn.Linear)][-1]
    nout = last.out_features // 2
    with torch.no_grad():
        last.bias[nout] = low - 3.0
        last.bias[nout + 1] = high + 3.0
    return net


def skill_batch(m, seed, onehot=False):
    g = torch.Generator().manual_seed(seed)
    b = {"obs": torch.randn(B, OBS, generator=g), "z": torch.randn(B, NZ, generator=g),
         "reward": torch.randn(B, generator=g), "next_obs": torch.randn(B, OBS, generator=g),
         "done": (torch.rand(B, generator=g) < 0.2).float()}
    for pre in ("", "next_"):
        b[pre + "prior_mean"], b[pre + "prior_log_std"], b[pre + "w"] = random_priors(B, m, NZ, g, onehot)
    return b


def flat_batch(seed):
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(B, OBS, generator=g), "act": 2 * torch.rand(B, ACT, generator=g) - 1,
            "reward": torch.randn(B, generator=g), "next_obs": torch.randn(B, OBS, generator=g),
            "done": (torch.rand(B, generator=g) < 0.2).float()}


def make_skill(regularizer, seed=0, m=3, alpha_target="divergence", wps=False):
    """wps: the weighted-prior start, its residual's last layer moved off zero (as after some training), so that
    every gradient path of the update is exercised."""
    torch.manual_seed(seed)
    if wps:
        policy = nets.WeightedPriorPolicy(OBS, NZ, HIDDEN, in_scale=SCALE, min_log_std=-2.0)
        with torch.no_grad():
            policy.net.net[-1].weight.normal_(0, 0.05)
            policy.net.net[-1].bias.normal_(0, 0.05)
    else:
        policy = nets.GaussianMLP(OBS, NZ, HIDDEN, in_scale=SCALE, min_log_std=-2.0)
    policy = with_clamped_log_stds(policy, -2.0, 2.0)
    return sac.SkillSAC(policy, OBS, NZ, HIDDEN, SCALE, GAMMA, TAU, *LRS, init_alpha=0.7, target_divergence=DELTA,
                        regularizer=regularizer, alpha_target=alpha_target)


def make_flat(seed=0):
    torch.manual_seed(seed)
    actor = with_clamped_log_stds(nets.SquashedGaussianActor(OBS, ACT, HIDDEN, in_scale=SCALE), -5.0, 2.0)
    return sac.FlatSAC(actor, OBS, ACT, HIDDEN, SCALE, GAMMA, TAU, *LRS, init_alpha=0.7,
                       target_entropy=TARGET_ENTROPY)


class Reference:
    """Textbook SAC: nn.Linear critics, autograd, three separate (unfused) Adam optimisers."""

    def __init__(self, agent):
        self.skill = isinstance(agent, sac.SkillSAC)
        self.wps = isinstance(agent.policy, nets.WeightedPriorPolicy)  # the policy reads the priors and w at s
        self.policy = copy.deepcopy(agent.policy)
        self.q = mlps_of(agent.critic)
        self.q_target = mlps_of(agent.critic_target)
        self.log_alpha = agent.log_alpha.detach().clone().requires_grad_(True)
        self.regularizer = getattr(agent, "regularizer", None)
        self.opts = [torch.optim.Adam(params, lr=lr) for params, lr in zip(self.params(), LRS)]

    def Q(self, nets_, obs, act):
        x = torch.cat([obs / SCALE, act], -1)
        return [net(x).squeeze(-1) for net in nets_]

    def divergence(self, mean, log_std, p_mean, p_log_std, w):
        pi = normal(mean, log_std)
        if self.regularizer == "weighted_kl":
            return sum(w[:, i] * kl_divergence(pi, normal(p_mean[:, i], p_log_std[:, i])) for i in range(w.shape[1]))
        return kl_divergence(pi, normal(*sac.product_prior(p_mean, p_log_std, w)))  # pi*: tested above

    def sample(self, obs, eps, priors=()):
        mean, log_std = self.policy(obs, *priors) if self.wps else self.policy(obs)
        u = mean + log_std.exp() * eps
        if self.skill:
            return u, mean, log_std
        a = torch.tanh(u)  # log pi(a) = log N(u; mean, std) - log |da/du|
        return a, (Normal(mean, log_std.exp()).log_prob(u) - TanhTransform().log_abs_det_jacobian(u, a)).sum(-1)

    def losses(self, b):
        """(critic loss, actor loss, alpha loss, q) as SPEC section 6 / Haarnoja et al. write them."""
        eps = torch.randn(2 * B, NZ if self.skill else ACT)  # the fast path draws s' and s noise in one call
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            if self.skill:
                next_priors = b["next_prior_mean"], b["next_prior_log_std"], b["next_w"]
                z_next, mean, log_std = self.sample(b["next_obs"], eps[:B], next_priors)
                soft = -alpha * self.divergence(mean, log_std, *next_priors)
            else:
                z_next, log_prob_next = self.sample(b["next_obs"], eps[:B])
                soft = -alpha * log_prob_next
            q_next = torch.min(*self.Q(self.q_target, b["next_obs"], z_next))
            y = b["reward"] + GAMMA * (1 - b["done"]) * (q_next + soft)
        q1, q2 = self.Q(self.q, b["obs"], b["z" if self.skill else "act"])
        q_loss = 0.5 * ((q1 - y) ** 2).mean() + 0.5 * ((q2 - y) ** 2).mean()
        frozen = [copy.deepcopy(q).requires_grad_(False) for q in self.q]
        if self.skill:
            priors = b["prior_mean"], b["prior_log_std"], b["w"]
            z, mean, log_std = self.sample(b["obs"], eps[B:], priors)
            reg = self.divergence(mean, log_std, *priors)
            a_loss = -(self.log_alpha * (reg.detach() - DELTA)).mean()
        else:
            z, reg = self.sample(b["obs"], eps[B:])
            a_loss = -(self.log_alpha * (reg.detach() + TARGET_ENTROPY)).mean()
        pi_loss = (alpha * reg - torch.min(*self.Q(frozen, b["obs"], z))).mean()
        return q_loss, pi_loss, a_loss, (q1.mean() + q2.mean()) / 2

    def params(self):
        return [[p for q in self.q for p in q.parameters()], list(self.policy.parameters()), [self.log_alpha]]

    def update(self, b):
        """Returns (losses, gradients per group); steps the three Adams and Polyak."""
        losses = self.losses(b)
        grads = [torch.autograd.grad(loss, params, retain_graph=True) for loss, params in zip(losses, self.params())]
        for opt, params, gs in zip(self.opts, self.params(), grads):
            for p, g in zip(params, gs):
                p.grad = g
            opt.step()
        with torch.no_grad():
            for qt, q in zip(self.q_target, self.q):
                for pt, p in zip(qt.parameters(), q.parameters()):
                    pt.mul_(1 - TAU).add_(TAU * p)
        return losses, grads


def fast_grads(agent):
    """The gradients the fast update handed to Adam, in the reference's groups and order."""
    critic = [g for j in range(agent.critic.n_q) for w, b in agent.critic.layers for g in (w.grad[j], b.grad[j])]
    return [critic, [p.grad for p in agent.policy.parameters()], [agent.log_alpha.grad]]


def assert_same_params(agent, ref, atol, rtol):
    for twin, mlps in [(agent.critic, ref.q), (agent.critic_target, ref.q_target)]:
        for mine, theirs in zip(mlps_of(twin), mlps):
            for a, r in zip(mine.parameters(), theirs.parameters()):
                torch.testing.assert_close(a, r, atol=atol, rtol=rtol)
    for a, r in zip(agent.policy.parameters(), ref.policy.parameters()):
        torch.testing.assert_close(a, r, atol=atol, rtol=rtol)
    torch.testing.assert_close(agent.log_alpha.detach(), ref.log_alpha.detach(), atol=atol, rtol=rtol)


CASES = [("weighted_kl", 3, False, False), ("weighted_kl", 3, True, False), ("weighted_kl", 1, False, False),
         ("product_prior", 3, False, False), ("product_prior", 3, True, False), ("product_prior", 1, False, False),
         ("flat", 0, False, False),  # and the weighted-prior start (wps):
         ("weighted_kl", 3, False, True), ("weighted_kl", 3, True, True), ("weighted_kl", 1, False, True),
         ("product_prior", 3, False, True)]


@pytest.mark.parametrize("regularizer", sac.REGULARIZERS)
def test_alpha_above_the_floor_tunes_the_kl_to_the_product_prior(regularizer):
    """alpha_target above_floor: log alpha's gradient is delta - E[KL(pi || pi*)] for both regularisers (for the
    weighted KL that is D - c), against torch.distributions; "divergence" keeps delta - E[D] (the weighted KL)."""
    b = skill_batch(3, 5, False)
    for target in sac.ALPHA_TARGETS:
        agent = make_skill(regularizer, m=3, alpha_target=target)
        with torch.no_grad():
            mean, log_std = agent.policy(b["obs"])
        pi, star = normal(mean, log_std), normal(*sac.product_prior(b["prior_mean"], b["prior_log_std"], b["w"]))
        if target == "divergence" and regularizer == "weighted_kl":
            tuned = sum(b["w"][:, i] * kl_divergence(pi, normal(b["prior_mean"][:, i], b["prior_log_std"][:, i]))
                        for i in range(3))
        else:
            tuned = kl_divergence(pi, star)
        agent.update(b)
        torch.testing.assert_close(agent.log_alpha.grad, DELTA - tuned.mean(), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("regularizer,m,onehot,wps", CASES)
def test_one_fast_update_equals_the_reference(regularizer, m, onehot, wps):
    agent = make_flat() if regularizer == "flat" else make_skill(regularizer, m=m, wps=wps)
    b = flat_batch(5) if regularizer == "flat" else skill_batch(m, 5, onehot)
    ref = Reference(agent)
    torch.manual_seed(7)
    out = agent.update(b)
    torch.manual_seed(7)
    (q_loss, pi_loss, _, q), grads = ref.update(b)
    for name, value in [("critic_loss", q_loss), ("actor_loss", pi_loss), ("q", q)]:
        torch.testing.assert_close(out[name], value.detach(), atol=1e-5, rtol=1e-5, msg=name)
    for group, (mine, theirs) in enumerate(zip(fast_grads(agent), grads)):
        assert len(mine) == len(theirs)
        for a, r in zip(mine, theirs):
            torch.testing.assert_close(a, r, atol=1e-5, rtol=1e-5, msg=f"group {group}")
    n = ACT if regularizer == "flat" else NZ
    last_bias_grad = fast_grads(agent)[1][-1]
    assert (last_bias_grad[[n, n + 1]] == 0).all() and (last_bias_grad[:n] != 0).all()  # clamped log stds: none
    assert_same_params(agent, ref, atol=1e-5, rtol=1e-5)  # after one Adam step and Polyak
    assert all(v.dim() == 0 for v in out.values())
    if regularizer == "flat":
        assert set(out) == {"critic_loss", "q", "actor_loss", "alpha", "entropy"}
    else:
        assert set(out) == {"critic_loss", "q", "actor_loss", "alpha", "divergence", "floor"}
        torch.testing.assert_close(out["alpha"], torch.tensor(0.7))
        floor = sac.prior_floor(b["prior_mean"], b["prior_log_std"], b["w"]).mean()
        torch.testing.assert_close(out["floor"], floor)
        assert (out["floor"] == 0) == (m == 1)  # exactly 0 with one prior
        assert (out["floor"] < 1e-6) == (m == 1 or onehot)  # one-hot: pi* is the chosen prior (up to rounding)


def test_both_regularisers_give_the_same_actor_step():
    """Same batch, same noise: the policy gradients agree; the critics' differ (c enters y)."""
    b = skill_batch(3, 11)
    grads = {}
    for reg in sac.REGULARIZERS:
        agent = make_skill(reg)
        torch.manual_seed(3)
        out = agent.update(b)
        grads[reg] = fast_grads(agent)
        grads[reg + "_floor"] = out["floor"]
    for a, r in zip(grads["weighted_kl"][1], grads["product_prior"][1]):
        torch.testing.assert_close(a, r, atol=1e-5, rtol=1e-5)
    assert grads["weighted_kl_floor"] > 0.1
    assert not torch.allclose(grads["weighted_kl"][0][0], grads["product_prior"][0][0])


def test_with_one_prior_both_regularisers_give_the_same_update():
    b = skill_batch(1, 12)
    outs, agents = {}, {}
    for reg in sac.REGULARIZERS:
        agents[reg] = make_skill(reg, m=1)
        torch.manual_seed(3)
        outs[reg] = agents[reg].update(b)
    for k in outs["weighted_kl"]:
        torch.testing.assert_close(outs["weighted_kl"][k], outs["product_prior"][k], atol=1e-6, rtol=1e-6)
    assert outs["weighted_kl"]["floor"] == 0
    for p, q in zip(*(list(a.policy.parameters()) + list(a.critic.parameters()) for a in agents.values())):
        torch.testing.assert_close(p, q, atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("regularizer", ["weighted_kl", "product_prior", "flat", "weighted_kl_wps"])
def test_fifty_fast_updates_stay_close_to_the_reference(regularizer):
    wps = regularizer.endswith("_wps")
    agent = make_flat() if regularizer == "flat" else make_skill(regularizer.removesuffix("_wps"), wps=wps)
    ref = Reference(agent)
    for t in range(50):
        b = flat_batch(100 + t) if regularizer == "flat" else skill_batch(3, 100 + t)
        torch.manual_seed(t)
        agent.update(b)
        torch.manual_seed(t)
        ref.update(b)
    assert_same_params(agent, ref, atol=1e-4, rtol=1e-3)


@pytest.mark.parametrize("regularizer", ["weighted_kl", "product_prior", "flat"])
def test_same_seed_same_numbers_bit_for_bit(regularizer):
    def run():
        agent = make_flat(seed=4) if regularizer == "flat" else make_skill(regularizer, seed=4)
        fields = (sac.FlatSAC.buffer_fields(OBS, ACT) if regularizer == "flat"
                  else sac.SkillSAC.buffer_fields(OBS, NZ, 3))
        buf = sac.ReplayBuffer(200, fields)
        for t in range(200):
            b = flat_batch(t) if regularizer == "flat" else skill_batch(3, t)
            buf.add(**{k: v[0] for k, v in b.items()})
        outs = [agent.update(buf.sample(B)) for _ in range(20)]
        return agent, outs
    (a1, o1), (a2, o2) = run(), run()
    for x, y in zip(o1, o2):
        assert all(torch.equal(x[k], y[k]) for k in x)
    for net1, net2 in [(a1.critic, a2.critic), (a1.policy, a2.policy), (a1.critic_target, a2.critic_target)]:
        assert all(torch.equal(p1, p2) for p1, p2 in zip(net1.parameters(), net2.parameters()))


def test_bf16_matmuls_are_close_but_not_equal():
    agent32, agent16 = make_skill("weighted_kl"), make_skill("weighted_kl")
    b = skill_batch(3, 9)
    torch.manual_seed(0)
    out32 = agent32.update(b)
    sac.set_matmul_precision("bf16")
    try:
        torch.manual_seed(0)
        out16 = agent16.update(b)
    finally:
        sac.set_matmul_precision("fp32")
    assert fastmlp._low_precision is None
    for k in ("critic_loss", "actor_loss", "q"):
        torch.testing.assert_close(out16[k], out32[k], atol=0.05, rtol=0.02)
    assert not torch.equal(out16["critic_loss"], out32["critic_loss"])


# ---- the learners as stage 04 uses them ----
def test_skill_sac_alpha_never_exceeds_max_alpha():
    """Updates whose KL stays far above delta push alpha up; the bound stops it (and only it)."""
    b = skill_batch(2, 0)
    b["prior_mean"] = b["prior_mean"] + 20.0  # priors far from pi: D >> delta for every update
    alphas = {}
    for max_alpha in (math.inf, 1.2):
        torch.manual_seed(0)
        agent = sac.SkillSAC(nets.GaussianMLP(OBS, NZ, [8]), OBS, NZ, [8], None, gamma=0.9, tau=0.1,
                             critic_lr=1e-3, actor_lr=1e-3, alpha_lr=0.05, init_alpha=1.0, target_divergence=1.0,
                             max_alpha=max_alpha)
        seen = []
        for _ in range(10):
            out = agent.update(b)
            assert out["divergence"] > 1.0  # the target is not reached: the alpha loss keeps pushing up
            seen.append(agent.log_alpha.detach().exp().item())
        alphas[max_alpha] = seen
    unbounded, bounded = alphas[math.inf], alphas[1.2]
    assert unbounded[-1] > 1.5 and all(a2 > a1 for a1, a2 in zip(unbounded, unbounded[1:]))  # the runaway
    assert max(bounded) <= 1.2 * (1 + 1e-6) and bounded[-1] == pytest.approx(1.2)  # held at the bound
    assert bounded[0] == pytest.approx(unbounded[0])  # below the bound the update is unchanged


def test_flat_sac_update_from_the_buffer_moves_every_network():
    torch.manual_seed(0)
    agent = sac.FlatSAC(nets.SquashedGaussianActor(4, 2, [8]), 4, 2, [8], None, 0.99, 0.5, 1e-2, 1e-2, 1e-2, 0.2,
                        -2.0)
    buf = sac.ReplayBuffer(32, sac.FlatSAC.buffer_fields(4, 2))
    for i in range(32):
        buf.add(obs=torch.randn(4), act=torch.rand(2) * 2 - 1, reward=float(i % 3), next_obs=torch.randn(4), done=0.0)
    before = [copy.deepcopy(x.state_dict()) for x in (agent.actor, agent.critic, agent.critic_target)]
    alpha0 = agent.log_alpha.item()
    with torch.enable_grad():  # as stage 04 calls it
        out = agent.update(buf.sample(16))
    assert all(torch.isfinite(v) and not v.requires_grad for v in out.values())
    for net, sd in zip((agent.actor, agent.critic, agent.critic_target), before):
        assert any(not torch.equal(v, sd[k]) for k, v in net.state_dict().items() if "in_scale" not in k)
    assert agent.log_alpha.item() != alpha0


def test_flat_actor_size_equals_bc_policy_size_in_every_profile():
    from mprrl import config
    for profile in ["default", "smoke"]:
        cfg = config.load(profile)
        assert cfg.rl.actor_hidden == cfg.skills.bc_hidden, profile  # bc_sac loads the BC weights unchanged
