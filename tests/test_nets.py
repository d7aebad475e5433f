"""The shared networks and their math: Gaussian KL/NLL/entropy and the squashed log-prob against
torch.distributions, the SPiRL VAE and prior losses, and the save/load round trips."""
import numpy as np
import pytest
import torch
from torch.distributions import Independent, Normal, TanhTransform, TransformedDistribution, kl_divergence

from mprrl.learners import nets
from mprrl import loading
from mprrl.infra.artifacts import save_torch


def gaussians(*shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g), 0.5 * torch.randn(*shape, generator=g)


def test_gaussian_kl_matches_torch_distributions():
    (mp, sp), (mq, sq) = gaussians(64, 10, seed=1), gaussians(64, 10, seed=2)
    ref = kl_divergence(Independent(Normal(mp, sp.exp()), 1), Independent(Normal(mq, sq.exp()), 1))
    torch.testing.assert_close(nets.gaussian_kl(mp, sp, mq, sq), ref)
    assert torch.allclose(nets.gaussian_kl(mp, sp, mp, sp), torch.zeros(64), atol=1e-6)


def test_gaussian_nll_and_entropy_match_torch_distributions():
    mean, log_std = gaussians(32, 10, seed=3)
    x = torch.randn(32, 10, generator=torch.Generator().manual_seed(4))
    dist = Independent(Normal(mean, log_std.exp()), 1)
    torch.testing.assert_close(nets.gaussian_nll(x, mean, log_std), -dist.log_prob(x))
    torch.testing.assert_close(nets.gaussian_entropy(log_std), dist.entropy())


def test_squashed_log_prob_matches_tanh_transformed_distribution():
    mean, log_std = gaussians(128, 8, seed=5)
    u = mean + log_std.exp() * torch.randn(128, 8, generator=torch.Generator().manual_seed(6))
    u = u.clamp(-4, 4)  # keep tanh(u) away from +-1, where the reference's atanh loses precision
    ref = TransformedDistribution(Normal(mean, log_std.exp()), [TanhTransform()]).log_prob(torch.tanh(u)).sum(-1)
    torch.testing.assert_close(nets.squashed_log_prob(u, mean, log_std), ref, rtol=1e-4, atol=1e-4)


def test_vae_shapes_range_and_loss_pieces():
    torch.manual_seed(0)
    vae = nets.SkillVAE(horizon=10, act_dim=8, latent_dim=10, hidden=[32, 32])
    actions = torch.rand(16, 10, 8) * 2 - 1
    mean, log_std = vae.encode(actions)
    assert mean.shape == log_std.shape == (16, 10)
    decoded = vae.decode(10 * torch.randn(16, 10))  # far-out z still decodes into the action box
    assert decoded.shape == (16, 10, 8) and decoded.abs().max() <= 1
    beta = 5e-4
    torch.manual_seed(1)
    loss, rec, kl = nets.vae_loss(vae, actions, beta)
    # the same pieces by hand: z ~ q with the same noise, MSE, KL to N(0, I) from torch.distributions
    torch.manual_seed(1)
    z = mean + log_std.exp() * torch.randn_like(mean)
    ref_rec = torch.nn.functional.mse_loss(vae.decode(z), actions)
    ref_kl = kl_divergence(Independent(Normal(mean, log_std.exp()), 1),
                           Independent(Normal(torch.zeros(10), torch.ones(10)), 1)).mean()
    torch.testing.assert_close(rec, ref_rec)
    torch.testing.assert_close(kl, ref_kl)
    torch.testing.assert_close(loss, ref_rec + beta * ref_kl / 10)  # SPiRL: KL is a mean over latent dims


def test_vae_learns_to_reconstruct():
    torch.manual_seed(0)
    base = torch.rand(4, 10, 8) * 2 - 1  # four distinct sequences: a latent code can tell them apart
    data = base.repeat(64, 1, 1)
    vae = nets.SkillVAE(10, 8, 4, [64, 64])
    opt = torch.optim.Adam(vae.parameters(), lr=3e-3)
    for _ in range(400):
        loss, rec, _ = nets.vae_loss(vae, data, 5e-4)
        opt.zero_grad()
        loss.backward()
        opt.step()
    baseline = ((data - data.mean(0)) ** 2).mean()
    with torch.no_grad():
        rec = ((vae.decode(vae.encode(data)[0]) - data) ** 2).mean()
    assert rec < 0.1 * baseline


def test_prior_loss_is_expected_nll_under_q_and_does_not_touch_q():
    torch.manual_seed(0)
    prior = nets.GaussianMLP(19, 10, [32], in_scale=np.full(19, 2.0, np.float32))
    obs = torch.randn(8, 19)
    q_mean, q_log_std = gaussians(8, 10, seed=7)
    q_mean.requires_grad_(True)
    q_log_std.requires_grad_(True)
    loss = nets.prior_loss(prior, obs, q_mean, q_log_std)
    # Monte Carlo reference: mean over z ~ q of -log p(z|s)
    p_mean, p_log_std = prior(obs)
    z = Normal(q_mean.detach(), q_log_std.detach().exp()).sample((20000,))
    mc = -Independent(Normal(p_mean.detach(), p_log_std.detach().exp()), 1).log_prob(z).mean()
    assert abs(loss.item() - mc.item()) < 0.02 * abs(mc.item()) + 0.05
    loss.backward()
    assert q_mean.grad is None and q_log_std.grad is None  # detached: the prior does not shape q
    assert all(p.grad is not None for p in prior.parameters())


def test_discriminator_features_use_both_scales():
    torch.manual_seed(0)
    disc = nets.Discriminator(19, 8, 3, [16], in_scale=np.full(19, 2.0, np.float32),
                              delta_scale=np.full(19, 0.01, np.float32))
    obs, act = torch.randn(5, 19), torch.randn(5, 8)
    nobs = obs + 0.01 * torch.randn(5, 19)
    x = torch.cat([obs / 2.0, act, (nobs - obs) / 0.01], -1)
    torch.testing.assert_close(disc(obs, act, nobs), disc.net(x))
    assert disc(obs, act, nobs).shape == (5, 3)


def test_loaders_round_trip(tmp_path):
    torch.manual_seed(0)
    scale = np.linspace(0.5, 2, 19).astype(np.float32)
    vae = nets.SkillVAE(10, 8, 10, [32, 32])
    priors = {"circle": nets.GaussianMLP(19, 10, [32], in_scale=scale), "pooled": nets.GaussianMLP(19, 10, [32])}
    save_torch(tmp_path / "skill_model.pt", nets.skill_model_blob(vae, priors, ["circle"]))
    actor = nets.SquashedGaussianActor(19, 8, [64, 64], in_scale=scale)
    save_torch(tmp_path / "bc_policy.pt", {"actor": nets.packed(actor)})
    disc = nets.Discriminator(19, 8, 3, [32], in_scale=scale, delta_scale=scale / 100)
    save_torch(tmp_path / "discriminator.pt", {"discriminator": nets.packed(disc), "prior_shapes": ["a", "b", "c"]})

    obs, z, act = torch.randn(4, 19), torch.randn(4, 10), torch.rand(4, 10, 8) * 2 - 1
    model = loading.skill_model(tmp_path / "skill_model.pt")
    assert set(model) == {"vae", "priors", "prior_shapes", "horizon", "latent_dim"}
    assert model["prior_shapes"] == ["circle"] and model["horizon"] == 10 and model["latent_dim"] == 10
    assert set(model["priors"]) == {"circle", "pooled"}
    torch.testing.assert_close(model["vae"].decode(z), vae.decode(z))
    torch.testing.assert_close(model["vae"].encode(act)[0], vae.encode(act)[0])
    for name, prior in priors.items():
        torch.testing.assert_close(model["priors"][name](obs)[0], prior(obs)[0])  # in_scale restored too
    assert not any(p.requires_grad for p in model["vae"].parameters())
    assert not model["priors"]["circle"].training

    bc = loading.bc_policy(tmp_path / "bc_policy.pt")
    assert isinstance(bc, nets.SquashedGaussianActor) and bc.hidden == [64, 64]
    torch.testing.assert_close(bc.act(obs), actor.act(obs))
    assert all(p.requires_grad for p in bc.parameters())  # bc_sac fine-tunes it

    loaded, shapes = loading.discriminator(tmp_path / "discriminator.pt")
    assert shapes == ["a", "b", "c"] and loaded.num_tasks == 3
    nobs = obs + 0.01
    torch.testing.assert_close(loaded(obs, act[:, 0], nobs), disc(obs, act[:, 0], nobs))


def test_loader_names_the_stage_when_file_missing(tmp_path):
    with pytest.raises(SystemExit, match="02_train_vae_priors.py"):
        loading.skill_model(tmp_path / "nope" / "skill_model.pt")
    with pytest.raises(SystemExit, match="03_train_discriminator.py"):
        loading.discriminator(tmp_path / "nope" / "discriminator.pt")


def test_prior_log_std_floor_is_kept_and_survives_saving():
    prior = nets.GaussianMLP(19, 10, [16], min_log_std=-2.0)
    with torch.no_grad():
        prior.net.net[-1].bias[10:] = -9.0  # raw log std far below the floor
    _, log_std = prior(torch.zeros(3, 19))
    assert torch.all(log_std == -2.0)
    again = nets.unpacked(nets.GaussianMLP, nets.packed(prior))
    assert again.min_log_std == -2.0 and torch.equal(again(torch.zeros(3, 19))[1], log_std)
    assert torch.all(nets.GaussianMLP(19, 10, [16])(torch.zeros(1, 19))[1] >= nets.LOG_STD_MIN)


# ---- the closed-loop skill decoder (skills.decoder: closed_loop, SPiRL's ClSPiRLMdl) ----
def closed_loop_vae(seed=0):
    torch.manual_seed(seed)
    return nets.SkillVAE(4, 3, 2, [16], obs_dim=5, obs_scale=np.linspace(0.5, 2, 5).astype(np.float32))


def test_closed_loop_vae_reads_the_states_step_by_step():
    vae = closed_loop_vae()
    actions, states, z = torch.rand(6, 4, 3) * 2 - 1, torch.randn(6, 4, 5), torch.randn(6, 2)
    window = vae.decode(z, states)
    assert window.shape == (6, 4, 3) and window.abs().max() <= 1
    for k in range(4):  # the window's k-th action is the decoder at the k-th state alone
        torch.testing.assert_close(window[:, k], vae.decode(z, states[:, k]))
    x = torch.cat([states[:, 0] / vae.obs_scale, z], -1)  # by hand: tanh(MLP(s / scale, z))
    torch.testing.assert_close(window[:, 0], torch.tanh(vae.decoder(x)))
    other = states.clone()
    other[:, 2] += 1.0
    assert not torch.allclose(vae.encode(actions, states)[0], vae.encode(actions, other)[0])  # q reads the states
    torch.testing.assert_close(vae.decode(z, other)[:, :2], window[:, :2])   # each action only its own state


def test_skill_policy_runs_a_skill_open_or_closed_loop():
    torch.manual_seed(0)
    open_vae, z, obs = nets.SkillVAE(4, 3, 2, [16]), torch.randn(1, 2), np.random.default_rng(0).normal(size=5)
    with torch.no_grad():
        run = nets.skill_policy(open_vae, z)
        steps = torch.as_tensor(np.stack([run(obs, k) for k in range(4)]))
        torch.testing.assert_close(steps, open_vae.decode(z)[0])
        vae = closed_loop_vae()
        run = nets.skill_policy(vae, z)
        at = lambda o: vae.decode(z, torch.as_tensor(o, dtype=torch.float32)[None])[0]
        torch.testing.assert_close(torch.as_tensor(run(obs, 0)), at(obs))
        torch.testing.assert_close(torch.as_tensor(run(obs + 1, 3)), at(obs + 1))  # the state it is given


def test_closed_loop_vae_loss_and_round_trip(tmp_path):
    vae = closed_loop_vae()
    actions, states = torch.rand(6, 4, 3) * 2 - 1, torch.randn(6, 4, 5)
    torch.manual_seed(1)
    loss, rec, kl = nets.vae_loss(vae, actions, 5e-4, states)
    torch.manual_seed(1)
    mean, log_std = vae.encode(actions, states)
    z = mean + log_std.exp() * torch.randn_like(mean)
    torch.testing.assert_close(rec, torch.nn.functional.mse_loss(vae.decode(z, states), actions))
    save_torch(tmp_path / "skill_model.pt", nets.skill_model_blob(vae, {"a": nets.GaussianMLP(5, 2, [8])}, ["a"]))
    loaded = loading.skill_model(tmp_path / "skill_model.pt")["vae"]
    assert loaded.closed_loop and loaded.obs_dim == 5
    torch.testing.assert_close(loaded.obs_scale, vae.obs_scale)
    torch.testing.assert_close(loaded.decode(z, states), vae.decode(z, states))
    assert "obs_scale" not in nets.SkillVAE(4, 3, 2, [16]).state_dict()  # open-loop blobs are as before
