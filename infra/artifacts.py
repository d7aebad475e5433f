"""Artifact I/O shared by every stage: atomic writes, input checks, saved configs, seeding.

Every file a stage writes goes through `atomic_write`: it is written to a temporary file in the same
folder and renamed into place, so an interrupted stage never leaves a half-written file that a later
stage (or `make`) would take for a finished one.
"""
import hashlib
import io
import json
import os
import random
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np

from infra import numerics
from infra.config import dump

# Which stage makes which artifact folder (for the "missing input" message).
MADE_BY = {
    "demos": "01_collect_demos.py (make demos)",
    "skills": "02_train_vae_priors.py (make skills)",
    "discriminator": "03_train_discriminator.py (make discriminator)",
    "rl": "04_train_mprrl.py (make rl)",
}


_UMASK = os.umask(0)
os.umask(_UMASK)


class MissingArtifact(SystemExit):
    pass


def stage_dir(cfg, *parts):
    """artifacts_dir/<parts...>, created if needed."""
    path = Path(cfg.artifacts_dir).joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def require(path, stage=None):
    """Return `path` if it exists, else exit with a message naming the artifact and its maker."""
    path = Path(path)
    if path.exists():
        return path
    if stage is None:  # guess the maker from the folder under artifacts_dir
        stage = next((v for k, v in MADE_BY.items() if k in path.parts), "an earlier stage")
    raise MissingArtifact(f"missing input artifact: {path}\n  it is made by {stage}; run that first "
                          f"(with the same --profile and artifacts_dir).")


def atomic_write(path, write):
    """Call write(tmp_path) and rename the result onto `path` only if it succeeded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_bytes(path, data: bytes):
    """Atomically write `data`; an existing file with the same bytes is left untouched, so its
    modification time stays and `make` does not rerun the stages after it."""
    path = Path(path)
    if path.exists() and path.stat().st_size == len(data) and path.read_bytes() == data:
        return path

    def _w(tmp):
        with open(tmp, "wb") as f:
            f.write(data)
    return atomic_write(path, _w)


def write_text(path, text: str):
    return write_bytes(path, text.encode())


def save_npz(path, **arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return write_bytes(path, buf.getvalue())


def load_npz(path, stage=None):
    with np.load(require(path, stage), allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def save_torch(path, obj):
    import torch
    buf = io.BytesIO()
    torch.save(obj, buf)
    return write_bytes(path, buf.getvalue())


def load_torch(path, stage=None):
    import torch
    return torch.load(require(path, stage), map_location="cpu", weights_only=False)


# ---- files a run resumes from (checkpoints): a SHA-256 digest beside each, checked on load -------
class CorruptArtifact(Exception):
    pass


def digest_path(path):
    return Path(f"{path}.sha256")


def save_torch_checked(path, obj):
    """save_torch, then the file's SHA-256 into <path>.sha256. A death between the two writes leaves
    a digest that does not match: the file is then refused, never trusted."""
    import torch
    buf = io.BytesIO()
    torch.save(obj, buf)
    data = buf.getvalue()
    write_bytes(path, data)
    write_text(digest_path(path), hashlib.sha256(data).hexdigest() + "\n")
    return path


def checked_bytes(path):
    """The bytes of a file saved by save_torch_checked; CorruptArtifact if they do not match its digest."""
    data, digest = Path(path).read_bytes(), digest_path(path)
    if not digest.exists():
        raise CorruptArtifact(f"{path}: no digest {digest.name} beside it")
    if hashlib.sha256(data).hexdigest() != digest.read_text().strip():
        raise CorruptArtifact(f"{path}: contents do not match {digest.name} (truncated or corrupt)")
    return data


def load_torch_checked(path):
    """The object saved by save_torch_checked; CorruptArtifact if the file is truncated, altered,
    unreadable or has no digest (a node died mid-write, a disk flipped bits)."""
    import torch
    data = checked_bytes(path)
    try:
        return torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)
    except Exception as e:  # a matching digest of a file torch cannot read: made by other code
        raise CorruptArtifact(f"{path}: unreadable ({type(e).__name__}: {e})") from None


def save_csv(path, df):
    return write_text(path, df.to_csv(index=False))


def save_figure(path, fig, dpi=120):
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    return write_bytes(path, buf.getvalue())


def save_config(cfg, folder, announce=True):
    """Write the resolved config beside a stage's artifacts as config.yaml; `announce`: print the one line
    that names it (a stage's copies beside each of its models stay silent; `-v` prints the config itself)."""
    path = write_text(Path(folder) / "config.yaml", dump(cfg))
    if announce:
        print(f"config: {path}", flush=True)
    return path


def derive_seed(*parts):
    """A 31-bit seed from the master seed and names/numbers, stable across processes and machines.

    Each model or run gets its own, so it is the same whether trained alone or with the rest.
    """
    ints = [p if isinstance(p, int) else zlib.crc32(str(p).encode()) for p in parts]
    return int(np.random.SeedSequence(ints).generate_state(1)[0] % 2**31)


EVAL_SEED_KEY = 10**6  # evaluation episodes: derive_seed(seed, EVAL_SEED_KEY, j), one fixed set for every run


def eval_reset_seeds(master_seed, n):
    """The reset seeds of the n evaluation episodes, shared by every run (and by outside learners)."""
    return [derive_seed(master_seed, EVAL_SEED_KEY, j) for j in range(n)]


# ---- skip what is up to date: a fingerprint of settings, inputs and code, written last ----------
def fingerprint(settings, files=()):
    """Hash of `settings` (JSON-able), the CPU numerics (the pins, or native: other numbers) and the bytes of
    `files` (input artifacts, source code)."""
    h = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    h.update(json.dumps(numerics.environment(), sort_keys=True).encode())
    for path in files:
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def is_up_to_date(folder, stamp):
    """True if `folder` was completed (mark_complete) with this fingerprint."""
    marker = Path(folder) / "fingerprint.txt"
    return marker.exists() and marker.read_text() == stamp


def mark_complete(folder, stamp):
    """Write the fingerprint last: a folder without it (an interrupted stage) is redone."""
    return write_text(Path(folder) / "fingerprint.txt", stamp)


def finish_run(run_dir, stamp, run, progress, evals, wall, **extra):
    """End an RL run (stage 04's or the SB3 peer's): mark it complete, write summary.json last (the Makefile's
    target for the run), print one line and return the summary. `run` is (case, method, seed), `progress`
    the per-episode table (env_steps, success, return), `evals` the evaluation rows."""
    case, method, k = run
    last = progress.tail(max(1, len(progress) // 10))
    steps = int(progress["env_steps"].iloc[-1])
    summary = {"case": case, "method": method, "seed": k, "episodes": len(progress), "env_steps": steps,
               **extra,
               "final_eval_success_rate": evals[-1]["eval_success_rate"],
               "final_eval_return": evals[-1]["eval_return"],
               "last10pct_success_rate": float(last["success"].mean()),
               "last10pct_return": float(last["return"].mean()),
               "wall_time_s": wall, "env_steps_per_s": steps / max(wall, 1e-9)}
    mark_complete(run_dir, stamp)
    write_text(Path(run_dir) / "summary.json", json.dumps(summary, indent=2) + "\n")
    print(f"[{case}/{method}/seed{k}] {summary['episodes']} episodes, {steps} env steps, final eval success "
          f"{summary['final_eval_success_rate']:.2f}, last-10% success {summary['last10pct_success_rate']:.2f}, "
          f"{wall:.0f} s ({summary['env_steps_per_s']:.0f} env steps/s)")
    return summary


def seed_everything(seed):
    """Seed Python, numpy and torch (the simulator is seeded through the env's reset(seed=...))."""
    import torch
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def fail(message):
    """Exit with a clear message (exit code 1) from a stage."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(1)
