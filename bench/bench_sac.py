"""Gradient updates per second: flat SAC, skill-space SAC (both regularisers) and Stable-Baselines3's SAC
on the same sizes, and where the kit's update spends its time.

Same networks for all (two 256x256 critics + targets, a 256x256 actor, batch 256, obs 19, act 8; skill
space: nz 10, m 3 priors), one thread, random data in the replay buffer (the update's cost does not
depend on the data). The learners are timed in interleaved rounds (best round each), so a load change
on a shared machine hits all of them alike. SB3 (bench/requirements-bench.txt) is optional.

The breakdown times one learner's update by sections with wall-clock timers (torch.profiler doubles
the update's time on a CPU and misattributes it): large matmuls (every dimension >= 128), small
matmuls (input and output layers), the optimiser (fused Adam + Polyak), sampling (the replay gather),
and small ops (the rest: elementwise steps, Python). The floor is the same matmul calls (recorded
from one update), each repeated back to back on copies of its inputs, best time summed: the least an
update with this math can cost. Last, the budget: the time per update that 1.75x and 2x SB3 allow, what
of it the update's matmuls take as they run inside it, and what is left for everything else (its other
aten calls, counted, the optimiser and Python), so the remaining gap is visible.

  .venv/bin/python bench/bench_sac.py [--updates 50] [--rounds 10] [--clock wall|cpu]
"""
import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mprrl import infra  # noqa: F401, E402  (first: pins the CPU numerics before numpy and torch load)
import numpy as np  # noqa: E402
import torch  # noqa: E402

from mprrl.learners import fastmlp, sac  # noqa: E402
from mprrl.learners.nets import GaussianMLP, SquashedGaussianActor  # noqa: E402
from torch.utils._python_dispatch import TorchDispatchMode  # noqa: E402

OBS, ACT, NZ, M, HIDDEN, BATCH = 19, 8, 10, 3, [256, 256], 256
LR, GAMMA, TAU = 3e-4, 0.99, 0.005
SB3 = "SB3 SAC 2.9.2"
clock = time.perf_counter


def fill(buffer, n=5000):
    buffer.storage[:n] = torch.randn(n, buffer.storage.shape[1])
    buffer.data["done"][:n] = (torch.rand(n) < 0.05).float()
    for k in ("w", "next_w"):
        if k in buffer.data:
            buffer.data[k][:n] = torch.softmax(torch.randn(n, M), -1)
    buffer.size = n
    return buffer


def flat_learner():
    agent = sac.FlatSAC(SquashedGaussianActor(OBS, ACT, HIDDEN), OBS, ACT, HIDDEN, None, GAMMA, TAU, LR, LR, LR,
                        1.0, -8.0)
    return agent, fill(sac.ReplayBuffer(10000, sac.FlatSAC.buffer_fields(OBS, ACT)))


def skill_learner(regularizer):
    agent = sac.SkillSAC(GaussianMLP(OBS, NZ, HIDDEN), OBS, NZ, HIDDEN, None, GAMMA, TAU, LR, LR, LR, 1.0, 5.0,
                         regularizer=regularizer)
    return agent, fill(sac.ReplayBuffer(10000, sac.SkillSAC.buffer_fields(OBS, NZ, M)))


def as_update(learner):
    agent, buffer = learner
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
    """{name: best updates/s over interleaved rounds} after a short warm-up of each.
    A name may map to (precision, update): the matmul precision is set around its rounds."""
    updates = {k: v if isinstance(v, tuple) else ("fp32", v) for k, v in updates.items()}
    for precision, update in updates.values():
        sac.set_matmul_precision(precision)
        for _ in range(10):
            update()
    best = dict.fromkeys(updates, 0.0)
    for _ in range(rounds):
        for name, (precision, update) in updates.items():
            sac.set_matmul_precision(precision)
            t = clock()
            for _ in range(n_updates):
                update()
            best[name] = max(best[name], n_updates / (clock() - t))
    sac.set_matmul_precision("fp32")
    return best


# ---- the breakdown: section timers around the update's parts (patched in, restored after) ----
def is_large(shape_a, shape_b):
    return min(shape_a[-2], shape_a[-1], shape_b[-1]) >= 128


class Sections:
    """Wall-clock time per section, summed; the outermost timed call only (matmul calls itself)."""

    def __init__(self):
        self.time, self.depth, self.calls, self.record = defaultdict(float), 0, [], False

    def wrap(self, f, section):
        def timed(*args):
            if self.depth:
                return f(*args)
            name = section(*args) if callable(section) else section
            self.depth += 1
            t = clock()
            out = f(*args)
            self.time[name] += clock() - t
            self.depth -= 1
            if self.record and name.endswith("matmuls"):
                self.calls.append((name, f, args))
            return out
        return timed


def matmul_section(a, b, *_):
    return "large matmuls" if is_large(a.shape, b.shape) else "small matmuls"


def linear_section(x, w, b):
    return "large matmuls" if is_large(x.shape, w.transpose(-1, -2).shape) else "small matmuls"


def breakdowns(learners, n_updates, rounds):
    """{name: (ms per update by section, floors in ms, n large calls, n calls)}: each learner's update timed
    by section in interleaved rounds (best round each), then its recorded matmuls replayed back to back."""
    s = Sections()
    patches = [(fastmlp, "matmul", matmul_section), (fastmlp, "linear", linear_section),
               (sac, "adam_step", "optimizer"), (sac, "polyak_update", "optimizer")]
    originals = [(mod, name, getattr(mod, name)) for mod, name, _ in patches]
    for mod, name, section in patches:
        setattr(mod, name, s.wrap(getattr(mod, name), section))
    updates = {name: (lambda agent=agent, sample=s.wrap(buffer.sample, "sampling"): agent.update(sample(BATCH)))
               for name, (agent, buffer) in learners.items()}
    try:
        for update in updates.values():
            for _ in range(10):
                update()
        best = {name: (float("inf"), {}) for name in updates}
        for _ in range(rounds):
            for name, update in updates.items():
                s.time.clear()
                t = clock()
                for _ in range(n_updates):
                    update()
                best[name] = min(best[name], (clock() - t, dict(s.time)), key=lambda x: x[0])
        calls, s.record = {}, True
        for name, update in updates.items():
            s.calls.clear()
            update()
            calls[name] = [(section, f, [a.clone() for a in args]) for section, f, args in s.calls]
    finally:
        for mod, name, f in originals:
            setattr(mod, name, f)
    # the floors: each recorded call on copies of its inputs, repeated back to back (its best time),
    # summed over the large calls and over all calls
    fastest = {name: [float("inf")] * len(cs) for name, cs in calls.items()}
    for _ in range(rounds):
        for name, cs in calls.items():
            for i, (_, f, args) in enumerate(cs):
                for _ in range(3):
                    t = clock()
                    f(*args)
                    fastest[name][i] = min(fastest[name][i], clock() - t)
    out = {}
    for name, (total, sections) in best.items():
        ms = {k: 1e3 * v / n_updates for k, v in sections.items()}
        ms["small ops"] = 1e3 * total / n_updates - sum(ms.values())
        ms["total"] = 1e3 * total / n_updates
        large = [t for t, (section, _, _) in zip(fastest[name], calls[name]) if section == "large matmuls"]
        floors = {"large matmuls": 1e3 * sum(large), "all matmuls": 1e3 * sum(fastest[name])}
        out[name] = ms, floors, len(large), len(calls[name])
    return out


class CountCalls(TorchDispatchMode):
    """Counts the aten calls made inside it (matmul ones apart)."""

    MATMULS = ("aten.mm", "aten.addmm", "aten.bmm", "aten.baddbmm")

    def __init__(self):
        super().__init__()
        self.matmuls = self.others = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if str(func).startswith(self.MATMULS):
            self.matmuls += 1
        else:
            self.others += 1
        return func(*args, **(kwargs or {}))


def aten_calls(learner):
    """(matmul calls, other aten calls) of one update."""
    agent, buffer = learner
    batch = buffer.sample(BATCH)
    with CountCalls() as counter:
        agent.update(batch)
    return counter.matmuls, counter.others


def print_budget(breakdown, rates, sb3_rate, calls):
    """What 1.75x and 2x SB3 allow per update against what the update's matmuls take inside it."""
    print(f"\n# The budget (fp32, ms per update; SB3 {1e3 / sb3_rate:.2f}): matmuls as timed inside the update "
          "(large + small); the rest = ms/update above - matmuls; left = budget - matmuls, for the rest")
    print(f"{'learner':<34}{'matmuls':>9}{'the rest':>10}{'aten calls':>12}" + "".join(
        f"{f'{x}x: budget':>14}{'left':>7}" for x in (1.75, 2.0)))
    for name, (ms, _, _, _) in breakdown.items():
        mm = ms.get("large matmuls", 0.0) + ms.get("small matmuls", 0.0)
        n_mm, n_other = calls[name]
        print(f"{name:<34}{mm:>9.2f}{1e3 / rates[name] - mm:>10.2f}{f'{n_other} + {n_mm}':>12}" + "".join(
            f"{1e3 / (x * sb3_rate):>14.2f}{1e3 / (x * sb3_rate) - mm:>7.2f}" for x in (1.75, 2.0)))
    print("aten calls: the update's other calls + its matmul calls; the rest is those other calls, the "
          "optimiser and Python")


def main():
    global clock
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=50, help="updates per timed round and learner")
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds (the best is reported)")
    parser.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                        help="wall: perf_counter (default); cpu: this thread's CPU time "
                             "(less noisy on a loaded machine)")
    args = parser.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.thread_time
    torch.set_num_threads(1)
    torch.manual_seed(0)

    kit = {"flat SAC": flat_learner, "skill SAC, weighted_kl": lambda: skill_learner("weighted_kl"),
           "skill SAC, product_prior": lambda: skill_learner("product_prior")}
    learners = {name: as_update(make()) for name, make in kit.items()}
    sb3 = sb3_update()
    if sb3 is not None:
        learners[SB3] = sb3
    learners.update({f"{name}, bf16": ("bf16", as_update(make())) for name, make in kit.items()})
    rates = best_rates(learners, args.updates, args.rounds)

    print(f"# SAC gradient updates/s (batch {BATCH}, critics 2x{HIDDEN} + targets, actor {HIDDEN}, obs {OBS}, "
          f"act {ACT}, skill space nz {NZ} m {M}; 1 thread, torch {torch.__version__}, numerics "
          f"{infra.numerics.mode()}, {args.clock} clock, "
          f"best of {args.rounds} interleaved rounds of {args.updates})")
    print(f"{'learner':<34}{'updates/s':>10}{'ms/update':>11}{'vs SB3':>8}")
    ref = rates.get(SB3)
    for name, r in rates.items():
        print(f"{name:<34}{r:>10.1f}{1000 / r:>11.2f}{(f'{r / ref:.2f}x' if ref else '-'):>8}")
    if sb3 is None:
        print("SB3 SAC: not installed (pip install -r bench/requirements-bench.txt)")
    print("bf16: rl.matmul_precision=bf16, the learner's matmul operands rounded to bf16 (not the same numbers)")

    print(f"\n# Where an update's time goes (fp32, ms per update, best of {args.rounds} rounds of {args.updates})")
    sections = ["large matmuls", "small matmuls", "optimizer", "sampling", "small ops", "total"]
    print(f"{'learner':<34}" + "".join(f"{s:>15}" for s in sections) + f"{'floor':>10}{'floor all':>11}")
    breakdown = breakdowns({k: make() for k, make in kit.items()}, args.updates, args.rounds)
    for name, (ms, floors, n_large, n_all) in breakdown.items():
        print(f"{name:<34}" + "".join(f"{ms.get(s, 0.0):>15.2f}" for s in sections)
              + f"{floors['large matmuls']:>10.2f}{floors['all matmuls']:>11.2f}")
    print(f"floor: the update's {n_large} large matmul calls alone, each repeated back to back, best times summed "
          f"(floor all: its {n_all} matmul calls); optimizer: fused Adam + Polyak; small ops: the rest "
          f"(elementwise, Python)")
    if ref:
        print_budget(breakdown, rates, ref, {name: aten_calls(make()) for name, make in kit.items()})


if __name__ == "__main__":
    main()
