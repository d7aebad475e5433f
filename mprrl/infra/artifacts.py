"""Artifact I/O shared by every stage: atomic writes, digests, input checks, saved configs, seeding.

Every file a stage writes goes through `atomic_write`: it is written to a temporary file in the same
folder and renamed into place, so an interrupted stage never leaves a half-written file that a later
stage (or `make`) would take for a finished one. Every artifact a later stage reads (npz, pt, the csv
and json it parses) also gets its SHA-256 in <file>.sha256 (`write_checked`); a stage takes an input
(`require`, `load_npz`, `load_torch`, `read_csv`, `read_json`) and calls a folder up to date
(`is_up_to_date`) only when the digests match, so a truncated or altered file is named and remade,
never used.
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

from mprrl.infra import numerics
from mprrl.infra.config import Config, dump

# Which stage makes which artifact folder (for the "missing input" message).
MADE_BY = {
    "demos": "01_collect_demos.py (make demos)",
    "skills": "02_train_vae_priors.py (make skills)",
    "discriminator": "03_train_discriminator.py (make discriminator)",
    "gates": "03b_check_gates.py (make gates)",
    "rl": "04_train_mprrl.py (make rl)",
    "peer": "bench/peer_sb3.py (make peer)",
}


_UMASK = os.umask(0)
os.umask(_UMASK)


class MissingArtifact(SystemExit):
    """A stage's input is missing or corrupt: exits with one line naming it, its stage and the remake command."""


class CorruptArtifact(Exception):
    pass


def stage_dir(cfg, *parts):
    """artifacts_dir/<parts...>, created if needed."""
    path = Path(cfg.artifacts_dir).joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def remake_command(stage):
    """`python <the stage's script> --profile .. key=value ..`: the maker with this process's profile and overrides
    (the stage that reads an artifact runs with the settings that made it)."""
    if not stage.endswith(")"):  # not a MADE_BY stage ("script (make target)"): no command to name
        return f"the stage that made it ({stage})"
    argv, kept = sys.argv[1:], []
    for i, arg in enumerate(argv):
        if arg in ("--profile", "--params") and i + 1 < len(argv):
            kept += [arg, argv[i + 1]]
        elif arg.startswith(("--profile=", "--params=")) or ("=" in arg and not arg.startswith("-")):
            kept.append(arg)
    return " ".join(["python", stage.split()[0], *kept])


def _maker(path, stage):
    """The stage that makes `path` (guessed from its folder under artifacts_dir when not given)."""
    return stage or next((v for k, v in MADE_BY.items() if k in Path(path).parts), "an earlier stage")


def _input_bytes(path, stage):
    """The bytes of a stage's input, its digest checked; else exit with one line naming the artifact, the stage
    that makes it and the command that remakes it."""
    path, stage = Path(path), _maker(path, stage)
    if not path.exists():
        raise MissingArtifact(f"missing input artifact: {path}; it is made by {stage}: run it first with "
                              f"`{remake_command(stage)}`")
    try:
        return checked_bytes(path)
    except CorruptArtifact as e:
        raise MissingArtifact(f"corrupt input artifact: {e}; it is made by {stage}: remake it with "
                              f"`{remake_command(stage)}`") from None


def require(path, stage=None):
    """Return `path` if it exists and matches its digest, else exit naming it (see _input_bytes)."""
    _input_bytes(path, stage)
    return Path(path)


def _parsed(path, stage, parse):
    """parse(the verified bytes of `path`); a file that matches its digest but does not parse is corrupt too."""
    data = _input_bytes(path, stage)
    try:
        return parse(data)
    except Exception as e:
        stage = _maker(path, stage)
        raise MissingArtifact(f"corrupt input artifact: {path}: unreadable ({type(e).__name__}: {e}); it is made by "
                              f"{stage}: remake it with `{remake_command(stage)}`") from None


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


def digest_path(path):
    return Path(f"{path}.sha256")


def write_checked(path, data: bytes):
    """write_bytes, then the file's SHA-256 into <path>.sha256. A death between the two writes leaves a digest
    that does not match: the file is then refused and remade, never trusted."""
    write_bytes(path, data)
    write_text(digest_path(path), hashlib.sha256(data).hexdigest() + "\n")
    return Path(path)


def checked_bytes(path):
    """The bytes of a file saved by write_checked; CorruptArtifact if they do not match its digest."""
    data, digest = Path(path).read_bytes(), digest_path(path)
    if not digest.exists():
        raise CorruptArtifact(f"{path}: no digest {digest.name} beside it")
    if hashlib.sha256(data).hexdigest() != digest.read_text().strip():
        raise CorruptArtifact(f"{path}: contents do not match {digest.name} (truncated or corrupt)")
    return data


def is_intact(path):
    """The file exists and matches its digest."""
    try:
        checked_bytes(path)
    except (CorruptArtifact, FileNotFoundError):
        return False
    return True


def remove_checked(path):
    """Delete a file and its digest (no orphan digest left behind)."""
    Path(path).unlink(missing_ok=True)
    digest_path(path).unlink(missing_ok=True)


def save_npz(path, **arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return write_checked(path, buf.getvalue())


def load_npz(path, stage=None):
    def parse(data):
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    return _parsed(path, stage, parse)


def save_torch(path, obj):
    import torch
    buf = io.BytesIO()
    torch.save(obj, buf)
    return write_checked(path, buf.getvalue())


save_torch_checked = save_torch  # the checkpoints' name for it


def load_torch(path, stage=None):
    """A saved object, its digest checked; a missing or corrupt file stops the stage (one line)."""
    import torch
    return _parsed(path, stage, lambda data: torch.load(io.BytesIO(data), map_location="cpu", weights_only=False))


def load_torch_checked(path):
    """The object saved by save_torch; CorruptArtifact if the file is truncated, altered, unreadable or has no
    digest (a node died mid-write, a disk flipped bits): for files a stage may redo (checkpoints)."""
    import torch
    data = checked_bytes(path)
    try:
        return torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)
    except Exception as e:  # a matching digest of a file torch cannot read: made by other code
        raise CorruptArtifact(f"{path}: unreadable ({type(e).__name__}: {e})") from None


def save_csv(path, df, checked=False):
    """A table; checked: with its digest (a table a later stage reads)."""
    data = df.to_csv(index=False).encode()
    return write_checked(path, data) if checked else write_bytes(path, data)


def read_csv(path, stage=None, **kwargs):
    """A table saved with save_csv(checked=True), its digest checked."""
    import pandas as pd
    return _parsed(path, stage, lambda data: pd.read_csv(io.BytesIO(data), **kwargs))


def save_json(path, obj, **kwargs):
    """A json file a later stage reads, with its digest."""
    return write_checked(path, json.dumps(obj, **kwargs).encode())


def read_json(path, stage=None):
    return _parsed(path, stage, json.loads)


def save_figure(path, fig, dpi=120):
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    return write_bytes(path, buf.getvalue())


ALWAYS_SAVED = ("profile", "domain", "seed")  # what every saved config names, whatever else it keeps


def save_config(cfg, folder, announce=True, sections=None):
    """Write the resolved config beside a stage's artifacts as config.yaml: all of it, or only ALWAYS_SAVED and
    `sections` (the settings that made a model, so a later change elsewhere in params.yaml leaves it as it is).
    `announce`: print the one line that names it (the copies beside each model stay silent)."""
    kept = cfg if sections is None else Config({k: v for k, v in cfg.items() if k in (*ALWAYS_SAVED, *sections)})
    path = write_text(Path(folder) / "config.yaml", dump(kept))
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
SELECTION_SEED_KEY = 2 * 10**6  # the skill stage's restart selection: derive_seed(seed, SELECTION_SEED_KEY, j)
SELECTION_AVOIDS = 10**4  # selection seeds are checked against this many evaluation seeds (every use is fewer)


def eval_reset_seeds(master_seed, n):
    """The reset seeds of the n evaluation episodes, shared by every run (and by outside learners)."""
    return [derive_seed(master_seed, EVAL_SEED_KEY, j) for j in range(n)]


def selection_reset_seeds(master_seed, n):
    """Reset seeds that judge the skill stage's restarts (skills.model_restarts): none of them is among the first
    SELECTION_AVOIDS evaluation seeds, which the gates, stage 04's evaluations and stage 05's rollouts draw from, so
    no restart is chosen on an episode that later measures it (31-bit hashes rarely meet; checked, not assumed)."""
    avoid, seeds, j = set(eval_reset_seeds(master_seed, SELECTION_AVOIDS)), [], 0
    while len(seeds) < n:
        seed = derive_seed(master_seed, SELECTION_SEED_KEY, j)
        if seed not in avoid and seed not in seeds:
            seeds.append(seed)
        j += 1
    return seeds


# ---- skip what is up to date: a fingerprint of settings, inputs and code, written last ----------
def fingerprint(settings, files=()):
    """Hash of `settings` (JSON-able), the CPU numerics (the pins, or native: other numbers) and the bytes of
    `files` (input artifacts, source code)."""
    h = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    h.update(json.dumps(numerics.environment(), sort_keys=True).encode())
    for path in files:
        if not Path(path).is_file():  # a moved source file: say so, not a FileNotFoundError deep in a stage
            raise MissingArtifact(f"a fingerprint hashes {path}, which does not exist: update the list of files "
                                  "that names it (moved or renamed?)")
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def is_up_to_date(folder, stamp):
    """True if `folder` was completed (mark_complete) with this fingerprint and its artifacts are intact: every
    .pt and .npz in it, and every other file with a digest beside it, matches its digest."""
    folder, marker = Path(folder), Path(folder) / "fingerprint.txt"
    if not (marker.exists() and marker.read_text() == stamp):
        return False
    checked = {p for p in folder.iterdir() if p.suffix in (".pt", ".npz")}
    checked |= {p.with_suffix("") for p in folder.glob("*.sha256")}
    return all(is_intact(p) for p in checked)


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
