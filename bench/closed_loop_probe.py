"""Does a closed-loop skill decoder fix P2? (peg v3 probe; SPiRL's ClSPiRLMdl, clvrai/spirl)

A skill VAE whose decoder acts on the current observation at every step, (s_t, z) -> a_t, and whose
encoder reads the window's actions and observations, q(z | a_t.., s_t..); then one skill prior p(z | s_t)
per shape on the frozen encoder's posteriors, as stage 02 (skills.* sizes, steps and rates). Each shape's
own prior alone: its mean z at every skill start, decoded closed loop for H steps, on the gates' 50
episodes. One model for the given shapes (all their demos), as a case model reads its prior shapes.
Writes nothing but stdout.

  python bench/closed_loop_probe.py --shapes circle,hexagon,triangle [key=value ...]
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402

import domains  # noqa: E402
from infra import artifacts, config  # noqa: E402
from learners import nets  # noqa: E402
from learners.demo_data import episode_rows, load_demos, split_episodes  # noqa: E402


class ClosedLoopVAE(nn.Module):
    def __init__(self, horizon, act_dim, obs_dim, latent_dim, hidden, obs_scale):
        super().__init__()
        self.latent_dim = latent_dim
        self.register_buffer("obs_scale", torch.as_tensor(obs_scale, dtype=torch.float32))
        self.encoder = nets.mlp(horizon * (act_dim + obs_dim), 2 * latent_dim, hidden)
        self.decoder = nets.mlp(obs_dim + latent_dim, act_dim, hidden)

    def encode(self, actions, states):
        x = torch.cat([actions, states / self.obs_scale], -1).flatten(-2)
        mean, log_std = self.encoder(x).chunk(2, -1)
        return mean, log_std.clamp(nets.LOG_STD_MIN, nets.LOG_STD_MAX)

    def decode(self, z, states):
        """z [B, nz], states [B, H, obs] (or [B, obs]) -> actions in [-1, 1]."""
        if states.dim() == 3:
            z = z[:, None].expand(-1, states.shape[1], -1)
        return torch.tanh(self.decoder(torch.cat([states / self.obs_scale, z], -1)))


def windows(demo, episodes, horizon):
    """(states [W, H, obs], actions [W, H, act]) of every H-step window inside an episode."""
    states, actions = [], []
    for e in episodes:
        rows = episode_rows(demo, e)
        n = len(rows) - horizon + 1
        if n > 0:
            idx = rows[np.arange(n)[:, None] + np.arange(horizon)[None, :]]
            states.append(demo["obs"][idx])
            actions.append(demo["actions"][idx])
    return torch.as_tensor(np.concatenate(states)), torch.as_tensor(np.concatenate(actions))


def success(env, vae, prior, seeds, horizon):
    wins = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            with torch.no_grad():
                z = prior(torch.as_tensor(obs, dtype=torch.float32)[None])[0]
            for _ in range(horizon):
                with torch.no_grad():
                    a = vae.decode(z, torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()
                obs, _, terminated, truncated, info = env.step(a)
                if terminated or truncated:
                    done, wins = True, wins + info["success"]
                    break
    return wins / len(seeds)


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--shapes", required=True)
    args, cfg = config.from_cli(parser)
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(0)
    domain, sk, shapes = domains.get(cfg.domain), cfg.skills, args.shapes.split(",")
    rng, scale = np.random.default_rng(0), domain.obs_scale(cfg.env)
    data = {}
    for shape in shapes:
        demo = load_demos(cfg, shape)
        train_eps, _ = split_episodes(demo, sk.held_out_fraction, cfg.seed, shape, domain.TASKS)
        data[shape] = windows(demo, train_eps, sk.horizon)
    states = torch.cat([data[s][0] for s in shapes])
    actions = torch.cat([data[s][1] for s in shapes])
    obs_dim, act_dim = states.shape[-1], actions.shape[-1]
    vae = ClosedLoopVAE(sk.horizon, act_dim, obs_dim, sk.latent_dim, sk.vae_hidden, scale)
    opt = torch.optim.Adam(vae.parameters(), lr=sk.lr)
    for step in range(sk.vae_steps):
        idx = torch.as_tensor(rng.integers(0, len(actions), sk.batch_size))
        mean, log_std = vae.encode(actions[idx], states[idx])
        z = mean + log_std.exp() * torch.randn_like(mean)
        rec = ((vae.decode(z, states[idx]) - actions[idx]) ** 2).mean()
        zeros = torch.zeros_like(mean)
        kl = nets.gaussian_kl(mean, log_std, zeros, zeros).mean()
        loss = rec + sk.beta * kl / sk.latent_dim
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    print(f"VAE: rec MSE {rec.item():.4f}, KL {kl.item():.1f}", flush=True)
    nets.frozen(vae)
    priors, post = {}, {}
    with torch.no_grad():
        for s in shapes:
            post[s] = vae.encode(data[s][1], data[s][0])
    for s in shapes:
        priors[s] = nets.GaussianMLP(obs_dim, sk.latent_dim, sk.prior_hidden, in_scale=scale,
                                     min_log_std=sk.prior_min_log_std)
    opt = torch.optim.Adam([w for p in priors.values() for w in p.parameters()], lr=sk.lr)
    for step in range(sk.prior_steps):
        total = 0
        for s in shapes:
            idx = torch.as_tensor(rng.integers(0, len(data[s][0]), sk.batch_size))
            total = total + nets.prior_loss(priors[s], data[s][0][idx, 0], post[s][0][idx], post[s][1][idx])
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
    print(f"priors: last batch NLL {total.item() / len(shapes):.2f}", flush=True)
    seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.gates.episodes)
    for s in shapes:
        nets.frozen(priors[s])
        env = domain.make_env(s, cfg.env)
        print(f"{s}: own prior mean, closed-loop decoder: {success(env, vae, priors[s], seeds, sk.horizon):.2f}",
              flush=True)
        env.close()


if __name__ == "__main__":
    main()
