"""The committed input store: the demos, models and gate tables a grid's runs read, kept with the results.

A grid that spans sittings needs the same input models in every sitting (a run's fingerprint hashes them), and
retraining them costs a sitting's first hours on the peg. So stages 01-03b's finished folders are copied into
results_dir/inputs/<folder>/ (the same layout as under artifacts_dir), each with manifest.json, written last:
the SHA-256 of every file, and the commit, CPU and date it was stored at. A folder without manifest.json (an
interrupted copy) is no stored folder.

  python -m mprrl.tools.inputs save    [--profile P] [key=value ...]   # finished folders of artifacts_dir -> store
  python -m mprrl.tools.inputs restore [--profile P] [key=value ...]   # stored folders artifacts_dir lacks -> there

`save` copies a folder once it is finished (its stage's completion marker written, every digest beside a file
matching), and again only if it changed. `restore` never touches a finished folder of artifacts_dir. It writes
the marker last and dates every restored file at the epoch, so `make` still asks each stage, and the stage
skips the folder only where its own fingerprint of settings, inputs and code says so (a stale stored model is
retrained, never used). The Makefile's pipeline goals restore first, and each of stages 01-03b saves after it.
"""
import contextlib
import datetime
import fcntl
import json
import os
import sys
from pathlib import Path

from mprrl.infra import artifacts
from mprrl.infra.run_store import cpu_info, git_state, sha256

MANIFEST = "manifest.json"
# The folders stage 04 and 05 read, each with the file its stage writes last: a stage folder's table, or the
# fingerprint of each model folder in it. Stage 03b's folders (the tables a domain's gates leave for stage 04, e.g.
# the peg's yaw oracle) have no fingerprint: one is finished when every file has its digest beside it, and the
# stage's stamp `done` (make's, after 03b) is written last.
STAGE_MARKERS = {"demos": "summary.csv", "skills": "metrics.csv", "discriminator": "metrics.csv", "gates": "done"}
MODEL_MARKER = "fingerprint.txt"
DIGESTED_STAGES = {"gates"}


class CorruptStoredInput(Exception):
    pass


def root(cfg):
    return Path(cfg.results_dir) / "inputs"


@contextlib.contextmanager
def locked(cfg):
    """One save or restore at a time (make -j2 saves after each of two stages running at once)."""
    Path(cfg.artifacts_dir).mkdir(parents=True, exist_ok=True)
    with open(Path(cfg.artifacts_dir) / ".input_store.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def units(base):
    """[(folder relative to base, its completion marker)]: each model folder of a stage, then the stage's own
    folder (its table is written after its models, and restored after them)."""
    found = []
    for stage, marker in STAGE_MARKERS.items():
        inner = None if stage in DIGESTED_STAGES else MODEL_MARKER
        if (base / stage).is_dir():
            found += [(d.relative_to(base), inner) for d in sorted((base / stage).iterdir()) if d.is_dir()]
        found.append((Path(stage), marker))
    return found


def finished_files(folder, marker):
    """{name: bytes} of a finished folder's files (not its subfolders), or None: no marker, or a file that does
    not match the digest beside it. marker None: finished when it has files and each has its digest beside it."""
    if not ((folder / marker).is_file() if marker else folder.is_dir()):
        return None
    files = {p.name: p.read_bytes() for p in sorted(folder.iterdir())
             if p.is_file() and not p.name.startswith(".")}
    if marker is None and (not files or any(f"{name}.sha256" not in files for name in files
                                            if not name.endswith(".sha256"))):
        return None
    for name, digest in files.items():
        checked = name.removesuffix(".sha256")
        if name != checked and sha256(files.get(checked, b"")) != digest.decode().strip():
            return None
    return files


def read_stored(folder):
    """{name: bytes} of a stored folder, each checked against manifest.json; None without a manifest;
    CorruptStoredInput naming the file otherwise."""
    path = folder / MANIFEST
    if not path.exists():
        return None
    try:
        digests = json.loads(path.read_text())["files"]
    except (ValueError, KeyError, TypeError):
        raise CorruptStoredInput(f"{path}: unreadable (not the JSON `input_store save` writes)") from None
    files = {name: (folder / name).read_bytes() if (folder / name).is_file() else None for name in digests}
    for name, data in files.items():
        if data is None or sha256(data) != digests[name]:
            raise CorruptStoredInput(f"{folder / name}: missing or does not match its digest in {MANIFEST}")
    return files


def save(cfg):
    """Copy every finished folder of artifacts_dir that the store lacks or holds otherwise; returns their names."""
    base, saved = Path(cfg.artifacts_dir), []
    for rel, marker in units(base):
        files = finished_files(base / rel, marker)
        dest = root(cfg) / rel
        try:
            same = files is not None and read_stored(dest) == files
        except CorruptStoredInput:
            same = False
        if files is None or same:
            continue
        (dest / MANIFEST).unlink(missing_ok=True)  # a stored folder being replaced is no stored folder meanwhile
        for stale in (p for p in dest.glob("*") if p.is_file() and p.name not in files):
            stale.unlink()
        for name, data in files.items():
            artifacts.write_bytes(dest / name, data)
        commit, dirty = git_state()
        record = {"folder": str(rel), "commit": commit, "dirty": dirty, "cpu": cpu_info(),
                  "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  "files": {name: sha256(data) for name, data in files.items()}}
        artifacts.write_text(dest / MANIFEST, json.dumps(record, indent=2, sort_keys=True) + "\n")
        saved.append(str(rel))
    return saved


def restore(cfg):
    """Write every stored folder that artifacts_dir does not hold finished into artifacts_dir (its marker last,
    every file dated at the epoch); returns their names. A corrupt stored folder stops it before any write."""
    base, stored = Path(cfg.artifacts_dir), []
    for rel, marker in units(root(cfg)):
        files = read_stored(root(cfg) / rel)
        if files is not None and finished_files(base / rel, marker) is None:
            stored.append((rel, marker, files))
    for rel, marker, files in stored:
        if marker:
            (base / rel / marker).unlink(missing_ok=True)  # an unfinished folder's old marker: not finished meanwhile
        for name in sorted(files, key=lambda n: n == marker):  # the marker last
            path = artifacts.write_bytes(base / rel / name, files[name])
            os.utime(path, (0, 0))
    return [str(rel) for rel, _, _ in stored]
