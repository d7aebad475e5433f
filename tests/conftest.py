"""Shared test helpers: run a stage as a user would, isolated artifacts dirs, compare saved tensors, poison demos,
lazily built smoke chains."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from mprrl import infra  # noqa: E402, F401  (first: pins the CPU numerics before numpy and torch load)
import numpy as np
import pytest
import torch
from filelock import FileLock

from mprrl.infra.artifacts import load_npz, save_npz


STAGES = {1: "01_collect_demos.py", 2: "02_train_vae_priors.py", 3: "03_train_discriminator.py",
          3.5: "03b_check_gates.py", 4: "04_train_mprrl.py", 5: "05_eval_plots.py"}


def store_record(domain):
    """The commit whose code made results/<domain>'s run and input stores, where they are declared a record that
    today's code would remake (results/<domain>/record.json), else None."""
    import json
    path = ROOT / "results" / domain / "record.json"
    return json.loads(path.read_text())["commit"] if path.is_file() else None


def saved_tensors(path):
    """Every tensor saved in a stage-02/03 artifact, by dotted name."""
    out = {}

    def walk(node, prefix):
        if isinstance(node, torch.Tensor):
            out[prefix] = node
        elif isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else str(k))
    walk(torch.load(path, weights_only=False), "")
    return out


def identical(path_a, path_b):
    """Two artifacts hold the same tensors under the same names, bit for bit (the leak tests)."""
    a, b = saved_tensors(path_a), saved_tensors(path_b)
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def run_stage(script, *args, check=True, timeout=900):
    """Run `python <script> args...` from the repo root; on failure show its output."""
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    proc = subprocess.run([sys.executable, str(ROOT / script), *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"{script} {' '.join(map(str, args))} exited {proc.returncode}\n"
                             f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-4000:]}")
    return proc


def isolated_artifacts(src, dst, files):
    """An artifacts dir `dst` holding only `files` (paths relative to `src`, a smoke chain's dir), with digests."""
    for f in files:
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src / f, dst / f)
        shutil.copy(src / f"{f}.sha256", dst / f"{f}.sha256")  # its digest: a stage takes no input without it
    return dst


def stage04(art, *extra, overrides=(), check=True):
    """Stage 04 on the smoke profile in artifacts dir `art`, its run store under it too. The overrides go in one
    contiguous block (argparse's positional list)."""
    return run_stage("04_train_mprrl.py", "--profile", "smoke", f"artifacts_dir={art}",
                     f"results_dir={art / 'results'}", *overrides, *extra, check=check)


def poison_demos(folder, names, seed=0):
    """Overwrite demos/<name>.npz in `folder` with random actions and noisy observations (the leak tests)."""
    rng = np.random.default_rng(seed)
    for name in names:
        demo = load_npz(folder / "demos" / f"{name}.npz")
        demo["actions"] = rng.uniform(-1, 1, demo["actions"].shape).astype(np.float32)
        demo["obs"] = demo["obs"] + rng.normal(0, 0.1, demo["obs"].shape).astype(np.float32)
        save_npz(folder / "demos" / f"{name}.npz", **demo)


class SmokeChain:
    """Stages run once per test session on the smoke profile of one domain into one temporary artifacts dir.
    Stage 3.5 is the gates (03b), which the Makefile runs before any RL run. Under `pytest -n` (make test) the
    workers share the folder: a file lock per stage lets one worker run it while another waits, and a marker
    file per stage tells every worker what is already built. A lock per stage, not per chain: a worker that
    needs stages 1-3 does not wait while another runs 04 and 05."""

    def __init__(self, root, domain="peg"):
        self.dir, self.domain = Path(root), domain
        self.dir.mkdir(parents=True, exist_ok=True)

    def args(self):
        return ["--profile", "smoke", f"domain={self.domain}", f"artifacts_dir={self.dir}",
                f"results_dir={self.dir / 'results'}"]

    def lock(self, n):
        """The lock of stage n: held while a worker runs it in the shared folder."""
        return FileLock(f"{self.dir}.stage{n}.lock")

    def upto(self, last):
        for n in sorted(n for n in STAGES if n <= last):
            with self.lock(n):
                marker = self.dir / f".stage{n}.done"
                if not marker.exists():
                    run_stage(STAGES[n], *self.args())
                    marker.touch()
        return self.dir


def shared_tmp(tmp_path_factory, name):
    """A temporary folder for this test session, the same for every xdist worker of it."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / name


@pytest.fixture(scope="session")
def smoke_chain(tmp_path_factory):
    return SmokeChain(shared_tmp(tmp_path_factory, "smoke_artifacts"))


@pytest.fixture(scope="session")
def maze_smoke_chain(tmp_path_factory):
    return SmokeChain(shared_tmp(tmp_path_factory, "maze_smoke_artifacts"), domain="maze")
