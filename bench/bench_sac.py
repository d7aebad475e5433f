"""Gradient updates per second: skill-space SAC, flat SAC, and Stable-Baselines3's SAC on the same sizes.

Same networks for all (two 256x256 critics + targets, a 256x256 actor, batch 256, obs 19, act 8),
one thread, random data in the replay buffer (the update cost does not depend on the data).
SB3 (bench/requirements-bench.txt) is optional: without it its row says "not installed".

  .venv/bin/python bench/bench_sac.py [--updates 300] [--repeats 3]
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


def rate(update, n_updates, repeats):
    """Best-of-repeats updates/s after a short warm-up."""
    for _ in range(20):
        update()
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n_updates):
            update()
        best = max(best, n_updates / (time.perf_counter() - t))
    return best


def fill(buffer, n=5000):
    for k, v in buffer.data.items():
        v[:n] = torch.randn_like(v[:n])
    buffer.data["done"][:n] = (torch.rand(n) < 0.05).float()
    buffer.size = n


def bench_flat(n, repeats):
    agent = sac.FlatSAC(SquashedGaussianActor(OBS, ACT, HIDDEN), OBS, ACT, HIDDEN, None, 0.99, 0.005,
                        3e-4, 3e-4, 3e-4, 0.1, -8.0)
    buffer = sac.ReplayBuffer(10000, sac.FlatSAC.buffer_fields(OBS, ACT))
    fill(buffer)
    return rate(lambda: agent.update(buffer.sample(BATCH)), n, repeats)


def bench_skill(n, repeats):
    agent = sac.SkillSAC(GaussianMLP(OBS, NZ, HIDDEN), OBS, NZ, HIDDEN, None, 0.99, 0.005,
                         3e-4, 3e-4, 3e-4, 0.1, 5.0)
    buffer = sac.ReplayBuffer(10000, sac.SkillSAC.buffer_fields(OBS, NZ, M))
    fill(buffer)
    buffer.data["w"][:] = buffer.data["next_w"][:] = 1.0 / M
    return rate(lambda: agent.update(buffer.sample(BATCH)), n, repeats)


def bench_sb3(n, repeats):
    try:
        import gymnasium as gym
        import stable_baselines3
        from stable_baselines3 import SAC
    except ImportError:
        return None, "not installed (pip install -r bench/requirements-bench.txt)"
    class Spaces(gym.Env):  # only the spaces matter: train() never steps the env
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(OBS, np.float32), {}

        def step(self, action):
            return np.zeros(OBS, np.float32), 0.0, False, False, {}

    env = Spaces()
    model = SAC("MlpPolicy", env, batch_size=BATCH, buffer_size=10000, learning_starts=0, device="cpu",
                policy_kwargs=dict(net_arch=HIDDEN), seed=0)
    rb = model.replay_buffer
    rb.observations[:5000] = np.random.randn(5000, 1, OBS)
    rb.next_observations[:5000] = np.random.randn(5000, 1, OBS)
    rb.actions[:5000] = np.random.uniform(-1, 1, (5000, 1, ACT))
    rb.rewards[:5000] = np.random.randn(5000, 1)
    rb.pos = 5000
    model._setup_learn(total_timesteps=1)  # logger etc., as learn() would
    return rate(lambda: model.train(gradient_steps=1, batch_size=BATCH), n, repeats), stable_baselines3.__version__


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300, help="updates per timed repeat")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (best is reported)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)

    flat = bench_flat(args.updates, args.repeats)
    skill = bench_skill(args.updates, args.repeats)
    sb3, sb3_note = bench_sb3(args.updates, args.repeats)
    # Not used by the kit: fp32 matmuls computed in bf16 on AMX/AVX512-BF16 CPUs (less precise).
    torch.set_float32_matmul_precision("medium")
    flat_bf16 = bench_flat(args.updates, args.repeats)
    sb3_bf16, _ = bench_sb3(args.updates, args.repeats)
    torch.set_float32_matmul_precision("highest")

    print(f"# SAC gradient updates/s (batch {BATCH}, critics 2x{HIDDEN}+targets, actor {HIDDEN}, "
          f"obs {OBS}, act {ACT}, 1 thread, torch {torch.__version__})")
    print(f"{'learner':<32}{'updates/s':>10}{'ms/update':>11}{'vs SB3':>8}")
    rows = [("skill-space SAC (nz=10, m=3)", skill, sb3), ("flat SAC", flat, sb3), (f"SB3 SAC {sb3_note}", sb3, sb3),
            ("flat SAC, bf16 matmul*", flat_bf16, sb3_bf16), ("SB3 SAC, bf16 matmul*", sb3_bf16, sb3_bf16)]
    for name, r, ref in rows:
        if r is None:
            print(f"{name:<32}{'-':>10}")
        else:
            print(f"{name:<32}{r:>10.1f}{1000 / r:>11.2f}{(f'{r / ref:.2f}x' if ref else '-'):>8}")
    print("* torch.set_float32_matmul_precision('medium'): not used by the kit, shown for reference "
          "(ratio against SB3 in the same mode)")


if __name__ == "__main__":
    main()
