"""Gradient updates per second: skill-space SAC, flat SAC, and Stable-Baselines3's SAC on the same sizes.

Same networks for all (two 256x256 critics + targets, a 256x256 actor, batch 256, obs 19, act 8),
one thread, random data in the replay buffer (the update cost does not depend on the data).
The learners are timed in interleaved rounds (best round each), so a load change on the shared
machine hits all of them alike. SB3 (bench/requirements-bench.txt) is optional.

  .venv/bin/python bench/bench_sac.py [--updates 200] [--rounds 4]
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from common import sac  # noqa: E402
from common.nets import GaussianMLP, SquashedGaussianActor  # noqa: E402

OBS, ACT, NZ, M, HIDDEN, BATCH = 19, 8, 10, 3, [256, 256], 256
LR, GAMMA, TAU = 3e-4, 0.99, 0.005


def fill(buffer, n=5000):
    for v in buffer.data.values():
        v[:n] = torch.randn_like(v[:n])
    buffer.data["done"][:n] = (torch.rand(n) < 0.05).float()
    buffer.size = n


def flat_update():
    agent = sac.FlatSAC(SquashedGaussianActor(OBS, ACT, HIDDEN), OBS, ACT, HIDDEN, None, GAMMA, TAU, LR, LR, LR,
                        1.0, -8.0)
    buffer = sac.ReplayBuffer(10000, sac.FlatSAC.buffer_fields(OBS, ACT))
    fill(buffer)
    return lambda: agent.update(buffer.sample(BATCH))


def skill_update():
    agent = sac.SkillSAC(GaussianMLP(OBS, NZ, HIDDEN), OBS, NZ, HIDDEN, None, GAMMA, TAU, LR, LR, LR, 1.0, 5.0)
    buffer = sac.ReplayBuffer(10000, sac.SkillSAC.buffer_fields(OBS, NZ, M))
    fill(buffer)
    buffer.data["w"][:] = buffer.data["next_w"][:] = 1.0 / M
    return lambda: agent.update(buffer.sample(BATCH))


def sb3_update():
    """SB3's SAC.train(gradient_steps=1) on the same sizes, or None if SB3 is not installed."""
    try:
        import gymnasium as gym
        from stable_baselines3 import SAC
        from stable_baselines3.common.logger import Logger
    except ImportError:
        return None

    class Spaces(gym.Env):  # only the spaces matter: train() never steps the env
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(OBS, np.float32), {}

        def step(self, action):
            return np.zeros(OBS, np.float32), 0.0, False, False, {}

    model = SAC("MlpPolicy", Spaces(), batch_size=BATCH, buffer_size=10000, learning_starts=0, device="cpu",
                learning_rate=LR, gamma=GAMMA, tau=TAU, policy_kwargs=dict(net_arch=HIDDEN), seed=0)
    rb = model.replay_buffer
    rb.observations[:5000] = np.random.randn(5000, 1, OBS)
    rb.next_observations[:5000] = np.random.randn(5000, 1, OBS)
    rb.actions[:5000] = np.random.uniform(-1, 1, (5000, 1, ACT))
    rb.rewards[:5000] = np.random.randn(5000, 1)
    rb.pos = 5000
    model.set_logger(Logger(folder=None, output_formats=[]))  # no log folder in /tmp
    model._setup_learn(total_timesteps=1)  # what learn() sets up before training
    return lambda: model.train(gradient_steps=1, batch_size=BATCH)


def best_rates(updates, n_updates, rounds):
    """{name: best updates/s over interleaved rounds} after a short warm-up of each."""
    for update in updates.values():
        for _ in range(20):
            update()
    best = dict.fromkeys(updates, 0.0)
    for _ in range(rounds):
        for name, update in updates.items():
            t = time.perf_counter()
            for _ in range(n_updates):
                update()
            best[name] = max(best[name], n_updates / (time.perf_counter() - t))
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=200, help="updates per timed round and learner")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved rounds (the best is reported)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)

    sb3 = sb3_update()
    learners = {"skill-space SAC (nz=10, m=3)": skill_update(), "flat SAC": flat_update()}
    if sb3 is not None:
        learners["SB3 SAC 2.9.2"] = sb3
    rates = best_rates(learners, args.updates, args.rounds)
    # Reference only (not used by the kit): fp32 matmuls computed in bf16 on AMX / AVX512-BF16 CPUs.
    torch.set_float32_matmul_precision("medium")
    bf16 = {"flat SAC, bf16 matmul*": flat_update()}
    if sb3 is not None:
        bf16["SB3 SAC, bf16 matmul*"] = sb3_update()
    rates_bf16 = best_rates(bf16, args.updates, args.rounds)
    torch.set_float32_matmul_precision("highest")

    print(f"# SAC gradient updates/s (batch {BATCH}, critics 2x{HIDDEN} + targets, actor {HIDDEN}, obs {OBS}, "
          f"act {ACT}, 1 thread, torch {torch.__version__}, best of {args.rounds} interleaved rounds)")
    print(f"{'learner':<32}{'updates/s':>10}{'ms/update':>11}{'vs SB3':>8}")
    for table, ref_name in [(rates, "SB3 SAC 2.9.2"), (rates_bf16, "SB3 SAC, bf16 matmul*")]:
        ref = table.get(ref_name)
        for name, r in table.items():
            print(f"{name:<32}{r:>10.1f}{1000 / r:>11.2f}{(f'{r / ref:.2f}x' if ref else '-'):>8}")
    if sb3 is None:
        print("SB3 SAC: not installed (pip install -r bench/requirements-bench.txt)")
    print("* torch.set_float32_matmul_precision('medium'): not used by the kit, for reference only")


if __name__ == "__main__":
    main()
