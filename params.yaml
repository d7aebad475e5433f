# mprrl-kit parameters: the one source of every hyperparameter and size.
# Types and ranges are declared in common/config.py (SCHEMA); a bad value stops a stage before work.
# Override on the command line:  python 01_collect_demos.py --profile smoke demos.per_shape=5 seed=7

seed: 0                      # master seed; every stage derives its seeds from it
artifacts_dir: artifacts     # where every stage writes (one folder per stage)
results_dir: results         # where stage 05 writes the figures and tables committed in the repo
torch_threads: 1             # threads per process; `make -j2` runs two processes on 2 cores

# Transfer cases: target shape -> prior shapes (demos of the target are used only by spirl_oracle).
cases:
  hexagon: [circle, square, triangle]
  square: [circle, hexagon, triangle]

env: {}

demos: {}

skills: {}

discriminator: {}

rl: {}

plots: {}

profiles:
  # CI smoke test: the whole chain in a few minutes on 2 cores. Numbers shrink, code paths do not.
  smoke:
    artifacts_dir: artifacts_smoke
    results_dir: artifacts_smoke/results
