"""Simulation speed per shape (one core): bare stepSimulation vs controller-included physics steps.

For each shape and each of three situations (free space; pressed on the rim; inserted, touching the
walls) it runs control steps holding the setpoint, and times the whole control step and, inside it,
only the `stepSimulation` calls (a timing wrapper), so both numbers come from the same contact
states. Then env steps/s of random actions from reset (episodes as an agent sees them).

  python bench/bench_sim.py [--steps 300] [key=value ...]      (make bench)
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import numpy as np  # noqa: E402
import pybullet  # noqa: E402

from common import config  # noqa: E402
from common.env import PegInHoleEnv  # noqa: E402
from common.shapes import SHAPES  # noqa: E402

parser = config.make_parser(__doc__)
parser.add_argument("--steps", type=int, default=300, help="control steps timed per situation")
args, cfg = config.from_cli(parser)

# ---- a timing wrapper around stepSimulation (common/sim.py calls it as p.stepSimulation) ----
bare = {"seconds": 0.0, "calls": 0}
_step = pybullet.stepSimulation


def timed_step(*a, **kw):
    t = time.perf_counter()
    _step(*a, **kw)
    bare["seconds"] += time.perf_counter() - t
    bare["calls"] += 1


pybullet.stepSimulation = timed_step

# Situations: (name, tip start relative to the rim centre, yaw, setpoint change per action)
SITUATIONS = [("free", [0.0, 0.0, 0.05], 0.0, [0.0, 0.0, 0.0]),
              ("rim", [0.006, 0.0, 0.001], 0.0, [0.0, 0.0, -0.002]),        # pressed on the top face
              ("in hole", [0.0, 0.0, -0.010], 0.0, [0.003, 0.0, -0.002])]   # pushed against a wall
rows = []
for shape in SHAPES:
    env = PegInHoleEnv(shape, **cfg.env)
    sim, n = env.sim, cfg.env.action_repeat
    row = {"shape": shape}
    for name, start, yaw, push in SITUATIONS:
        sim.reset(sim.hole_pos + start, yaw)
        for _ in range(10):      # settle into the situation (not timed)
            sim.control_step(sim.setpoint + push, yaw, [800.0] * 3, 15.0, n)
        bare["seconds"], bare["calls"] = 0.0, 0
        t = time.perf_counter()
        for _ in range(args.steps):
            sim.control_step(sim.setpoint, yaw, [800.0] * 3, 15.0, n)   # hold the situation
        total = time.perf_counter() - t
        row[f"{name} bare/s"] = bare["calls"] / bare["seconds"]
        row[f"{name} ctrl/s"] = bare["calls"] / total
        row[f"{name} ratio"] = total / bare["seconds"]
    # env steps/s: random actions from reset, episodes as an agent sees them
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t, steps = time.perf_counter(), 0
    while steps < args.steps * 2:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        steps += 1
        if term or trunc:
            env.reset(seed=steps)
    row["env steps/s"] = steps / (time.perf_counter() - t)
    env.close()
    rows.append(row)

# ---- table ----
cols = list(rows[0])
print("\nphysics steps/s: bare stepSimulation vs with the controller; ratio = controller-included time / bare time")
print(" | ".join(f"{c:>13}" for c in cols))
for r in rows:
    print(" | ".join(f"{r[c]:>13}" if isinstance(r[c], str) else f"{r[c]:>13.2f}" if "ratio" in c
                     else f"{r[c]:>13.0f}" for c in cols))
