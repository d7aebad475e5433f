"""common/sac.py: losses by hand on tiny tensors, the weighted KL against torch.distributions, the
replay buffer's stored weights, the batched twin critic against separate MLPs, Polyak, and one
combined update against three separate optimiser steps."""
import copy
import math

import pytest
import torch
from torch.distributions import Independent, Normal, kl_divergence

from common import nets, sac


def normal(mean, log_std):
    return Independent(Normal(mean, log_std.exp()), 1)


# ---- the weighted multi-prior KL ----
def test_weighted_kl_is_weighted_sum_of_torch_kl_divergences():
    g = torch.Generator().manual_seed(0)
    B, m, nz = 5, 3, 4
    mean, log_std = torch.randn(B, nz, generator=g), 0.3 * torch.randn(B, nz, generator=g)
    p_mean, p_log_std = torch.randn(B, m, nz, generator=g), 0.3 * torch.randn(B, m, nz, generator=g)
    w = torch.softmax(torch.randn(B, m, generator=g), -1)
    kls = sac.prior_kls(mean, log_std, p_mean, p_log_std)
    assert kls.shape == (B, m)
    ref = sum(w[:, i] * kl_divergence(normal(mean, log_std), normal(p_mean[:, i], p_log_std[:, i])) for i in range(m))
    torch.testing.assert_close(sac.weighted_kl(kls, w), ref)
    # one-hot weights pick one prior's KL
    onehot = torch.zeros(B, m)
    onehot[:, 1] = 1
    torch.testing.assert_close(sac.weighted_kl(kls, onehot),
                               kl_divergence(normal(mean, log_std), normal(p_mean[:, 1], p_log_std[:, 1])))


# ---- losses by hand ----
def test_skill_critic_target_by_hand():
    reward = torch.tensor([1.0, -2.0])
    done = torch.tensor([0.0, 1.0])
    q_next = torch.tensor([[3.0, 5.0], [4.0, 2.0]])  # [n_q, B]: min over critics = [3, 2]
    wkl_next = torch.tensor([2.0, 7.0])  # Gamma(s') = -wkl
    y = sac.skill_critic_target(reward, done, q_next, wkl_next, alpha=0.5, gamma=0.9)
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


def test_skill_actor_loss_by_hand():
    q_pi = torch.tensor([[1.0, 6.0], [2.0, 4.0]])  # min = [1, 4]
    wkl = torch.tensor([3.0, 1.0])
    # mean(0.1 * [3, 1] - [1, 4]) = mean([-0.7, -3.9]) = -2.3
    torch.testing.assert_close(sac.skill_actor_loss(q_pi, wkl, 0.1), torch.tensor(-2.3))


def test_flat_actor_loss_by_hand():
    q_pi = torch.tensor([[1.0, 6.0], [2.0, 4.0]])
    log_prob = torch.tensor([-2.0, 4.0])
    torch.testing.assert_close(sac.flat_actor_loss(q_pi, log_prob, 0.5), torch.tensor(((-1 - 1) + (2 - 4)) / 2))


def test_divergence_alpha_loss_by_hand_and_direction():
    log_alpha = torch.tensor(math.log(0.1), requires_grad=True)
    wkl = torch.tensor([7.0, 9.0], requires_grad=True)
    loss = sac.divergence_alpha_loss(log_alpha, wkl, target_divergence=5.0)
    torch.testing.assert_close(loss, -log_alpha.detach() * 3.0)  # mean KL 8 - delta 5
    loss.backward()
    assert wkl.grad is None  # KL detached: the alpha loss does not move the policy
    assert log_alpha.grad.item() == pytest.approx(-3.0)  # KL above delta -> descent raises alpha
    log_alpha.grad = None
    sac.divergence_alpha_loss(log_alpha, torch.tensor([1.0]), 5.0).backward()
    assert log_alpha.grad.item() == pytest.approx(4.0)  # KL below delta -> alpha falls


def test_entropy_alpha_loss_by_hand():
    log_alpha = torch.tensor(0.0, requires_grad=True)
    log_prob = torch.tensor([10.0, 6.0])  # log pi + target entropy = [2, -2]: mean 0, no push
    sac.entropy_alpha_loss(log_alpha, log_prob, target_entropy=-8.0).backward()
    assert log_alpha.grad.item() == pytest.approx(0.0)
    log_alpha.grad = None
    sac.entropy_alpha_loss(log_alpha, torch.tensor([12.0]), -8.0).backward()  # entropy -12 < -8
    assert log_alpha.grad.item() == pytest.approx(-4.0)  # descent raises alpha


# ---- replay buffer ----
def test_replay_buffer_returns_the_weights_stored_with_each_transition():
    torch.manual_seed(0)
    buf = sac.ReplayBuffer(6, {"obs": (2,), "w": (3,), "next_w": (3,), "reward": ()})
    def weights_of(i):  # distinct, row-normalised weights per transition id
        w = torch.tensor([i + 1.0, 2 * i + 1.0, 1.0])
        return w / w.sum()
    for i in range(9):  # wraps around: ids 3..8 remain
        buf.add(obs=[i, -i], w=weights_of(i), next_w=weights_of(i + 100), reward=float(i))
    assert len(buf) == 6
    batch = buf.sample(64)
    ids = batch["obs"][:, 0].long()
    assert set(ids.tolist()) <= set(range(3, 9)) and len(set(ids.tolist())) > 1
    for row, i in enumerate(ids.tolist()):
        torch.testing.assert_close(batch["w"][row], weights_of(i))
        torch.testing.assert_close(batch["next_w"][row], weights_of(i + 100))
        assert batch["reward"][row].item() == i and batch["obs"][row, 1].item() == -i
    # a checkpoint round trip keeps contents and position
    other = sac.ReplayBuffer(6, {"obs": (2,), "w": (3,), "next_w": (3,), "reward": ()})
    other.load_state_dict(buf.state_dict())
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
    # detach_params: same values, gradients reach the input only
    act.requires_grad_(True)
    q_d = twin(obs, act, detach_params=True)
    torch.testing.assert_close(q_d, q)
    q_d.sum().backward()
    assert act.grad is not None and all(p.grad is None for p in twin.parameters())


def test_twin_q_default_init_is_bounded_like_nn_linear():
    twin = sac.TwinQ(19, 8, [256, 256])
    for w in twin.weights:
        bound = 1 / math.sqrt(w.shape[1])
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


# ---- one combined update == three separate optimiser steps from the same point ----
def tiny_skill_batch(B=6, obs_dim=4, nz=3, m=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(B, obs_dim, generator=g), "z": torch.randn(B, nz, generator=g),
            "reward": torch.randn(B, generator=g), "next_obs": torch.randn(B, obs_dim, generator=g),
            "done": (torch.arange(B) % 3 == 0).float(),
            "w": torch.softmax(torch.randn(B, m, generator=g), -1),
            "next_w": torch.softmax(torch.randn(B, m, generator=g), -1),
            "prior_mean": torch.randn(B, m, nz, generator=g), "prior_log_std": 0.2 * torch.randn(B, m, nz, generator=g),
            "next_prior_mean": torch.randn(B, m, nz, generator=g),
            "next_prior_log_std": 0.2 * torch.randn(B, m, nz, generator=g)}


def test_skill_sac_update_equals_separate_steps():
    torch.manual_seed(1)
    obs_dim, nz, m = 4, 3, 2
    agent = sac.SkillSAC(nets.GaussianMLP(obs_dim, nz, [8]), obs_dim, nz, [8], None, gamma=0.9, tau=0.1,
                         critic_lr=1e-2, actor_lr=2e-2, alpha_lr=3e-2, init_alpha=0.5, target_divergence=1.0)
    b = tiny_skill_batch(obs_dim=obs_dim, nz=nz, m=m)
    policy, critic, target = copy.deepcopy(agent.policy), copy.deepcopy(agent.critic), copy.deepcopy(agent.critic_target)
    log_alpha = agent.log_alpha.detach().clone().requires_grad_(True)

    torch.manual_seed(2)
    agent.update(b)

    # reference: the SPEC formulas written out, each loss stepped by its own (unfused) Adam
    torch.manual_seed(2)
    alpha = log_alpha.detach().exp()
    with torch.no_grad():
        z_next, mn, lsn = policy.sample(b["next_obs"])
        kl_next = torch.stack([kl_divergence(normal(mn, lsn), normal(b["next_prior_mean"][:, i], b["next_prior_log_std"][:, i]))
                               for i in range(m)], -1)
        gamma_next = -(b["next_w"] * kl_next).sum(-1)
        y = b["reward"] + 0.9 * (1 - b["done"]) * (torch.min(*target(b["next_obs"], z_next)) + alpha * gamma_next)
    q1, q2 = critic(b["obs"], b["z"])
    q_loss = 0.5 * ((q1 - y) ** 2).mean() + 0.5 * ((q2 - y) ** 2).mean()
    z_pi, mean, log_std = policy.sample(b["obs"])
    kl = torch.stack([kl_divergence(normal(mean, log_std), normal(b["prior_mean"][:, i], b["prior_log_std"][:, i]))
                      for i in range(m)], -1)
    wkl = (b["w"] * kl).sum(-1)
    frozen = copy.deepcopy(critic).requires_grad_(False)
    pi_loss = (alpha * wkl - torch.min(*frozen(b["obs"], z_pi))).mean()
    a_loss = (-log_alpha * (wkl.detach() - 1.0)).mean()
    for loss, params, lr in [(q_loss, list(critic.parameters()), 1e-2), (pi_loss, list(policy.parameters()), 2e-2),
                             (a_loss, [log_alpha], 3e-2)]:
        opt = torch.optim.Adam(params, lr=lr)
        opt.zero_grad()
        grads = torch.autograd.grad(loss, params, retain_graph=True)
        for p, g in zip(params, grads):
            p.grad = g
        opt.step()
    with torch.no_grad():
        for t, o in zip(target.parameters(), critic.parameters()):
            t.mul_(0.9).add_(0.1 * o)

    for a, r in [(agent.critic, critic), (agent.policy, policy), (agent.critic_target, target)]:
        for pa, pr in zip(a.parameters(), r.parameters()):
            torch.testing.assert_close(pa, pr, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(agent.log_alpha.detach(), log_alpha.detach())


def test_skill_sac_alpha_never_exceeds_max_alpha():
    """Updates whose KL stays far above delta push alpha up; the bound stops it (and only it)."""
    obs_dim, nz, m = 4, 3, 2
    b = tiny_skill_batch(obs_dim=obs_dim, nz=nz, m=m)
    b["prior_mean"] = b["prior_mean"] + 20.0  # priors far from pi: sum_i w_i KL >> delta for every update
    alphas = {}
    for max_alpha in (math.inf, 1.2):
        torch.manual_seed(0)
        agent = sac.SkillSAC(nets.GaussianMLP(obs_dim, nz, [8]), obs_dim, nz, [8], None, gamma=0.9, tau=0.1,
                             critic_lr=1e-3, actor_lr=1e-3, alpha_lr=0.05, init_alpha=1.0, target_divergence=1.0,
                             max_alpha=max_alpha)
        seen = []
        for _ in range(10):
            out = agent.update(b)
            assert out["kl"] > 1.0  # the target is not reached: the alpha loss keeps pushing up
            seen.append(agent.log_alpha.detach().exp().item())
        alphas[max_alpha] = seen
    unbounded, bounded = alphas[math.inf], alphas[1.2]
    assert unbounded[-1] > 1.5 and all(a2 > a1 for a1, a2 in zip(unbounded, unbounded[1:]))  # the runaway
    assert max(bounded) <= 1.2 * (1 + 1e-6) and bounded[-1] == pytest.approx(1.2)  # held at the bound
    assert bounded[0] == pytest.approx(unbounded[0])  # below the bound the update is unchanged


def test_flat_sac_update_runs_and_moves_every_network():
    torch.manual_seed(0)
    agent = sac.FlatSAC(nets.SquashedGaussianActor(4, 2, [8]), 4, 2, [8], None, 0.99, 0.5, 1e-2, 1e-2, 1e-2, 0.2, -2.0)
    buf = sac.ReplayBuffer(32, sac.FlatSAC.buffer_fields(4, 2))
    for i in range(32):
        buf.add(obs=torch.randn(4), act=torch.rand(2) * 2 - 1, reward=float(i % 3), next_obs=torch.randn(4), done=0.0)
    before = [copy.deepcopy(x.state_dict()) for x in (agent.actor, agent.critic, agent.critic_target)]
    alpha0 = agent.log_alpha.item()
    out = agent.update(buf.sample(16))
    assert all(torch.isfinite(v) for v in out.values())
    for net, sd in zip((agent.actor, agent.critic, agent.critic_target), before):
        assert any(not torch.equal(v, sd[k]) for k, v in net.state_dict().items() if k in sd and v.dtype.is_floating_point
                   and "in_scale" not in k)
    assert agent.log_alpha.item() != alpha0


def test_flat_actor_size_equals_bc_policy_size_in_every_profile():
    from common import config
    for profile in ["default", "smoke"]:
        cfg = config.load(profile)
        assert cfg.rl.actor_hidden == cfg.skills.bc_hidden, profile  # bc_sac loads the BC weights unchanged
