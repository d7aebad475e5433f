"""Does labelling the prior's own states with the expert fix P2? (peg v3 probe; DAgger, Ross et al. 2011)

For one shape's own prior (the model bench/prior_fit_rollouts.py picks): roll out its mean skill on
--episodes training episodes (reset seeds apart from the gates'), label every visited state with the field
expert's next H actions there (a look-ahead in a saved copy of the simulation, the expert's demo noise),
encode the labels with the frozen VAE, fine-tune the prior on demos + all labels so far, then measure
the prior mean alone on the gates' 50 episodes. Repeat --iterations times. Writes nothing but stdout.

  python bench/dagger_probe.py --shape hexagon [--iterations 3] [--episodes 100] [key=value ...]
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mprrl import infra  # noqa: F401, E402  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import numpy as np  # noqa: E402
import torch  # noqa: E402

from mprrl import domains  # noqa: E402
from mprrl import config  # noqa: E402
from mprrl.infra import artifacts  # noqa: E402
from mprrl.learners import nets, rollout  # noqa: E402
from mprrl.learners.demo_data import action_windows, split_episodes, window_states  # noqa: E402
from prior_fit_rollouts import expert_window, model_of  # noqa: E402


def labelled_rollouts(env, expert, act, seeds, horizon):
    """The prior's closed-loop skills on these episodes; at every visited state the expert's next window."""
    obs_rows, windows, window_obs, wins = [], [], [], 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        expert.reset(np.random.default_rng([seed, 1]))
        done = False
        while not done:
            for k in range(act.horizon):
                a = act(obs, k)
                obs_rows.append(obs.copy())
                actions, states = expert_window(env, expert, obs, horizon, with_states=True)
                windows.append(actions)
                window_obs.append(states)
                obs, _, terminated, truncated, info = env.step(a)
                if terminated or truncated:
                    done, wins = True, wins + info["success"]
                    break
    as32 = lambda rows: np.stack(rows).astype(np.float32)
    return as32(obs_rows), as32(windows), as32(window_obs), wins / len(seeds)


def finetune(prior, obs, q_mean, q_log_std, steps, batch_size, lr, rng):
    opt = torch.optim.Adam(prior.parameters(), lr=lr)
    for _ in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(obs), batch_size))
        loss = nets.prior_loss(prior, obs[idx], q_mean[idx], q_log_std[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return loss.item()


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--shape", required=True)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--steps", type=int, default=10000, help="fine-tuning steps per iteration")
    args, cfg = config.from_cli(parser)
    torch.set_num_threads(cfg.torch_threads)
    domain, shape, sk = domains.get(cfg.domain), args.shape, cfg.skills
    gate_seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.gates.episodes)
    folder, model = model_of(cfg, shape)
    vae, prior = model["vae"], model["priors"][shape]
    for p in prior.parameters():
        p.requires_grad_(True)
    demo = loading.demos(cfg, shape)
    train_eps, _ = split_episodes(demo, sk.held_out_fraction, cfg.seed, shape, domain.TASKS)
    obs, acts = action_windows(demo, train_eps, sk.horizon)
    obs, acts = torch.as_tensor(obs), torch.as_tensor(acts)
    states = torch.as_tensor(window_states(demo, train_eps, sk.horizon))
    env = domain.make_env(shape, cfg.env)
    expert, rng = domain.make_expert(env, cfg.demos), np.random.default_rng(7)
    print(f"{shape} ({folder}): {len(obs)} demo windows", flush=True)
    for it in range(args.iterations + 1):
        prior.eval()
        gate = rollout.success_rate(env, rollout.prior_actor(model, shape), gate_seeds)
        print(f"iteration {it}: own prior mean alone on the gates' episodes {gate:.2f} ({time.strftime('%X')})",
              flush=True)
        if it == args.iterations:
            break
        seeds = [artifacts.derive_seed(cfg.seed, "dagger", shape, it, j) for j in range(args.episodes)]
        new_obs, new_acts, new_states, rate = labelled_rollouts(env, expert, rollout.prior_actor(model, shape),
                                                                seeds, sk.horizon)
        obs, acts = torch.cat([obs, torch.as_tensor(new_obs)]), torch.cat([acts, torch.as_tensor(new_acts)])
        states = torch.cat([states, torch.as_tensor(new_states)])
        with torch.no_grad():
            q_mean, q_log_std = vae.encode(acts, states)
        prior.train()
        loss = finetune(prior, obs, q_mean, q_log_std, args.steps, sk.batch_size, sk.lr, rng)
        print(f"  rollouts {rate:.2f} success, +{len(new_obs)} labelled states ({len(obs)} in all); "
              f"fine-tuned {args.steps} steps, last batch NLL {loss:.2f}", flush=True)


if __name__ == "__main__":
    main()
