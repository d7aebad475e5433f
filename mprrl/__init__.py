"""mprrl-kit: Multi-Prior Regularized RL on a family of tasks that differ in dynamics.

The layers, each importing only those below it (tests/test_layers.py holds the code to it):
  mprrl/infra      config machinery, artifacts and digests, the CPU numerics, the run and input stores
  mprrl/learners   networks, SAC, the weight rules, rollouts, statistics: no domain, no method
  mprrl/domains    the families (peg, maze): simulator, expert, schema; found by the registry
  mprrl/methods.py, config.py, loading.py, gates.py   the method registry and rule builders, the kit's
                   params.yaml schema, the digest-checked loads, the gates' codes
  mprrl/report     stage 05's reading of runs, and each domain's figures.py
  mprrl/tools      command lines beside the stages; the stages 01-05 are the scripts at the top of the checkout
Importing the package pins the CPU numerics (mprrl/infra/numerics.py) before numpy and torch load, and registers
every domain's gymnasium ids, lazily: `import mprrl; gym.register_envs(mprrl); gym.make("mprrl/PointMazeT-v0")`.
"""
from mprrl.infra import numerics  # noqa: F401  (first: before numpy and torch load)
from mprrl import domains as _domains

_domains.register_envs()
