"""Simulation speed per shape (one core): bare stepSimulation vs the controller and the environment.

For each shape and each of three situations (free space; pressed on the rim; inserted, pushed
against a wall) it settles into the situation, then times env.step with an action that holds the
setpoint (controller + environment), then PandaSim.control_step alone, and inside both only the
`stepSimulation` calls (a timing wrapper), so all numbers come from the same contact states. Rounds
are short and interleaved over shapes and situations, and the best round of each is kept (the
machine may be shared). Printed per physics step: bare us, controller us, controller+env us, the
ratio controller+env / bare and the overhead above bare in us (and the env's part of it). Then env
steps/s of random actions from reset (episodes as an agent sees them). Last, where the controller's time
goes in contact: PandaSim.control_step again with every pybullet call it makes timed by name (per physics
step: the state read, inverse dynamics, the torque command; per control step, shown per physics step:
Jacobian, mass matrix, forward kinematics), the rest being numpy and Python, against the budget that
1.3x bare physics leaves (0.3 x bare for controller and env together).

  python bench/bench_sim.py [--steps 20] [--rounds 15] [--env-steps 300] [key=value ...]   (make bench)
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mprrl import infra  # noqa: F401, E402  (first: pins the CPU numerics before numpy and torch load)
import numpy as np  # noqa: E402
import pybullet  # noqa: E402

from mprrl import config  # noqa: E402
from mprrl.domains.peg.env import PegInHoleEnv  # noqa: E402
from mprrl.domains.peg.shapes import SHAPES  # noqa: E402

# Situations: (name, tip start relative to the rim centre, yaw, setpoint change per settling action)
SITUATIONS = [("free", [0.0, 0.0, 0.05], 0.0, [0.0, 0.0, 0.0]),
              ("rim", [0.006, 0.0, 0.001], 0.0, [0.0, 0.0, -0.002]),        # pressed on the top face
              ("in hole", [0.0, 0.0, -0.010], 0.0, [0.003, 0.0, -0.002])]   # pushed against a wall
K_TRANS, K_YAW = [800.0] * 3, 15.0

# ---- timing wrappers around pybullet calls (mprrl/domains/peg/sim.py calls them as p.<name>) ----
_clock = time.perf_counter
CONTROLLER_CALLS = {"getJointStates": "state read", "calculateInverseDynamics": "inv. dynamics",
                    "setJointMotorControlArray": "torque set", "calculateJacobian": "Jacobian",
                    "calculateMassMatrix": "mass matrix", "getLinkState": "fwd kinematics"}


def time_calls(run, names=("stepSimulation",)):
    """({name: seconds}, whole seconds) of run(), the pybullet calls `names` wrapped in timers meanwhile."""
    spent = dict.fromkeys(names, 0.0)
    originals = {name: getattr(pybullet, name) for name in names}

    def timer(name, call):
        def timed_call(*a, **kw):
            t = _clock()
            out = call(*a, **kw)
            spent[name] += _clock() - t
            return out
        return timed_call
    for name, call in originals.items():
        setattr(pybullet, name, timer(name, call))
    try:
        t = _clock()
        run()
        whole = _clock() - t
    finally:
        for name, call in originals.items():
            setattr(pybullet, name, call)
    return spent, whole


def timed(run):
    """(bare, whole) seconds of run(): the stepSimulation calls inside it, and all of it."""
    spent, whole = time_calls(run)
    return spent["stepSimulation"], whole


def settle(sim, situation, n):
    """Reset into `situation` and settle there (10 control steps, not timed); returns its yaw."""
    _, start, yaw, push = situation
    sim.reset(sim.hole_pos + start, yaw)
    for _ in range(10):
        sim.control_step(sim.setpoint + push, yaw, K_TRANS, K_YAW, n)
    return yaw


def time_situation(env, situation, steps):
    """(bare, whole) us per physics step of `steps` env.steps holding `situation`, and the same of as many
    PandaSim.control_steps alone, from where they left off."""
    sim, n = env.sim, env.cfg.action_repeat
    yaw = settle(sim, situation, n)
    hold = np.zeros(8, np.float32)
    hold[4:] = env.stiffness_action(K_TRANS, K_YAW)
    with_env = timed(lambda: [env.step(hold) for _ in range(steps)])
    controller = timed(lambda: [sim.control_step(sim.setpoint, yaw, K_TRANS, K_YAW, n) for _ in range(steps)])
    per_step = 1e6 / (steps * n)
    return tuple(x * per_step for x in with_env), tuple(x * per_step for x in controller)


def best_of_rounds(envs, steps, rounds):
    """{(shape, situation): ((bare, controller+env), (bare, controller)) us per physics step}: of each,
    the round whose whole time is least (a shared machine only adds time), in interleaved rounds."""
    best = {}
    for _ in range(rounds):
        for shape, env in envs.items():
            for situation in SITUATIONS:
                key = (shape, situation[0])
                new = time_situation(env, situation, steps)
                old = best.get(key, new)
                best[key] = tuple(min(a, b, key=lambda x: x[1]) for a, b in zip(old, new))
    return best


# ---- the controller's breakdown: every pybullet call of control_step timed by name ----
def controller_breakdown(envs, steps, rounds):
    """{(shape, situation): ({call: us}, whole us) per physics step} of control_step in contact, best round."""
    best = {}
    for _ in range(rounds):
        for shape, env in envs.items():
            sim, n = env.sim, env.cfg.action_repeat
            for situation in SITUATIONS[1:]:
                name, yaw = situation[0], settle(sim, situation, n)
                hold = lambda: [sim.control_step(sim.setpoint, yaw, K_TRANS, K_YAW, n) for _ in range(steps)]
                spent, whole = time_calls(hold, ["stepSimulation", *CONTROLLER_CALLS])
                per_step = 1e6 / (steps * n)
                new = ({k: v * per_step for k, v in spent.items()}, whole * per_step)
                best[(shape, name)] = min(best.get((shape, name), new), new, key=lambda x: x[1])
    return best


def print_breakdown(best, table):
    """The controller's time per physics step by call, and what 1.3x bare physics leaves for it and the env."""
    print("\n# Where the controller's time goes in contact (control_step, us per physics step, best round; "
          "the timers add ~0.3 us per call)")
    head = "".join(f"{label:>15}" for label in CONTROLLER_CALLS.values())
    print(f"{'':>18} | {'bare':>6}{head}{'numpy+Python':>14} | {'ctrl':>6}{'1.3x allows':>12}{'env':>6}")
    for (shape, name), (spent, whole) in best.items():
        calls = "".join(f"{spent[k]:>15.1f}" for k in CONTROLLER_CALLS)
        rest = whole - sum(spent.values())
        (bare, with_env), (c_bare, ctrl) = table[(shape, name)]
        env = with_env - bare - (ctrl - c_bare)
        print(f"{shape + ', ' + name:>18} | {spent['stepSimulation']:>6.1f}{calls}{rest:>14.1f} | "
              f"{whole - spent['stepSimulation']:>6.1f}{0.3 * bare:>12.1f}{env:>6.1f}")
    print("ctrl: control_step above its stepSimulation calls; 1.3x allows: 0.3 x bare, for ctrl and env "
          "together; env: env.step above control_step (from the table above)")


def env_steps_per_second(env, steps):
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t, n = time.perf_counter(), 0
    while n < steps:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        n += 1
        if term or trunc:
            env.reset(seed=n)
    return n / (time.perf_counter() - t)


def print_table(best, title):
    print(f"\n{title} (numerics {infra.numerics.mode()})\n"
          "us per physics step: bare stepSimulation, controller+env (env.step); "
          "ratio = controller+env / bare;\noverhead = controller+env - bare, of which the controller "
          "(PandaSim.control_step alone) and the env")
    for name, *_ in SITUATIONS:
        print(f"\n{name:>9} | {'bare':>6} {'+ctrl+env':>9} | {'ratio':>5} | "
              f"{'overhead':>8} {'ctrl':>5} {'env':>5}")
        for shape in SHAPES:
            (b, w), (cb, cw) = best[(shape, name)]
            ctrl = cw - cb
            print(f"{shape:>9} | {b:6.1f} {w:9.1f} | {w / b:5.2f} | {w - b:8.1f} {ctrl:5.1f} {w - b - ctrl:5.1f}")
    contact = [w / b for (_, name), ((b, w), _) in best.items() if name != "free"]
    over = [w - b for (b, w), _ in best.values()]
    print(f"\nin contact: ratio {min(contact):.2f}-{max(contact):.2f} (the peg's design aims at <= 1.3); "
          f"overhead {min(over):.1f}-{max(over):.1f} us per physics step")


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--steps", type=int, default=20, help="env steps timed per situation and round")
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds; the best is kept")
    parser.add_argument("--env-steps", type=int, default=300, help="random-action env steps timed per shape")
    args, cfg = config.from_cli(parser)
    envs = {shape: PegInHoleEnv(shape, **cfg.env) for shape in SHAPES}
    best = best_of_rounds(envs, args.steps, args.rounds)
    print_table(best, f"best of {args.rounds} interleaved rounds of {args.steps} env steps "
                      f"({cfg.env.action_repeat} physics steps each)")
    print("\nenv steps/s, random actions from reset: " + ", ".join(
        f"{shape} {env_steps_per_second(env, args.env_steps):.0f}" for shape, env in envs.items()))
    print_breakdown(controller_breakdown(envs, args.steps, args.rounds), best)
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
