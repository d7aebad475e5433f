"""The committed run store: each finished RL run's small outputs and where they came from.

results_dir/runs/<case>/<method>/seed<k>/ holds a copy of the run's progress.csv, eval.csv and summary.json,
its policy.pt (what acting reads of its checkpoint.pt: the policy and the weight rule's state, ~0.3 MB of ~5; not
the critic, the replay or the optimisers) and provenance.json, written last: the run's fingerprints, its input
models' digests, the commit, the CPU, the torch / MKL build and the numerics settings it ran with, its wall time
and date, and the SHA-256 of each stored file. A folder without provenance.json (a copy that was interrupted) is
no stored run. Runs stored before policy.pt existed (the maze's v4 grid) have none: their provenance lists no
digest for it.

Committed with the results, the store lets stage 05 rebuild its tables, curves and rollout GIFs (from policy.pt;
the figures that read the replay buffer still need checkpoint.pt) without artifacts/, and
stage 04 count a run as done when its stored fingerprint equals today's, so a grid can be finished over
several sittings or machines. The fingerprint hashes the run's input models (artifacts); the settings and
code part is stored beside it, so a checkout without artifacts (CI) can still tell a stale run.
"""
import datetime
import hashlib
import io
import json
import os
import platform
import subprocess
from pathlib import Path

from mprrl.infra import artifacts, config, layout, numerics

FILES = ("progress.csv", "eval.csv", "summary.json")  # what every stored run holds besides provenance.json
POLICY = "policy.pt"  # acting_state of the run's checkpoint.pt, where it had one when stored
PROVENANCE = "provenance.json"
CPU_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "avx512_bf16", "amx_tile")
NUMERICS_ENV = ("MPRRL_NUMERICS", *numerics.PINS, "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class CorruptStoredRun(Exception):
    pass


def root(cfg):
    return Path(cfg.results_dir) / "runs"


def run_dir(cfg, case, method, k):
    return root(cfg) / case / method / f"seed{k}"


def sha256(data):
    return hashlib.sha256(data).hexdigest()


# ---- where a run came from ----
def git_state():
    """(commit, dirty) of the kit's checkout; dirty = code changed beside the commit (results/ not counted:
    the store itself is written there during a grid). (None, None) outside a git checkout."""
    def git(*args):
        return subprocess.run(["git", "-C", str(config.ROOT), *args], capture_output=True, text=True, check=True,
                              timeout=30).stdout.strip()
    try:
        return git("rev-parse", "HEAD"), bool(git("status", "--porcelain", "--", ".", ":(exclude)results"))
    except (OSError, subprocess.SubprocessError):
        return None, None


def cpu_info():
    """The CPU's model name and which of CPU_FLAGS it has (Linux /proc/cpuinfo; elsewhere the model only)."""
    model, flags = platform.processor() or platform.machine(), None
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"model": model, "flags": flags}
    fields = dict(line.split(":", 1) for line in text.splitlines()[:60] if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    if "flags" in fields:
        flags = [f for f in CPU_FLAGS if f in fields["flags"].split()]
    return {"model": fields.get("model name", model), "flags": flags}


def torch_build():
    """torch's version, its MKL and the CPU code path ATen picked here."""
    import torch
    mkl = [line.strip(" -") for line in torch.__config__.show().splitlines() if "Math Kernel Library" in line]
    return {"torch": torch.__version__, "mkl": mkl[0] if mkl else None,
            "mkl_available": torch.backends.mkl.is_available(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability()}


def provenance(cfg, run, fingerprint, settings_fingerprint, inputs, wall_time_s, files, backfilled=False):
    case, method, k = run
    commit, dirty = git_state()
    return {"case": case, "method": method, "seed": k, "profile": cfg.profile,
            "fingerprint": fingerprint, "settings_code_fingerprint": settings_fingerprint, "inputs": inputs,
            "commit": commit, "dirty": dirty, "cpu": cpu_info(), **torch_build(),
            "numerics": numerics.mode(), "env": {v: os.environ[v] for v in NUMERICS_ENV if v in os.environ},
            "python": platform.python_version(), "wall_time_s": wall_time_s,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "backfilled": backfilled, "files": files}


# ---- what acting needs of a checkpoint ----
def acting_state(checkpoint):
    """The part of a stage-04 checkpoint that rebuilds the run's deterministic actor (mprrl/learners/rollout.py), in the
    checkpoint's own layout: the policy's state_dict and the weight rule's state. A rule that reads the critic
    to act (the critic-guided one) cannot be rebuilt from it: the critic (~0.6 MB) is not kept."""
    return {"agent": {"policy": checkpoint["agent"]["policy"]}, "rule": checkpoint["rule"]}


def policy_bytes(checkpoint_path):
    """policy.pt's bytes from a run's checkpoint.pt (its digest checked), or None where there is none."""
    if not Path(checkpoint_path).exists():
        return None
    import torch
    buffer = io.BytesIO()
    torch.save(acting_state(artifacts.load_torch_checked(checkpoint_path)), buffer)
    return buffer.getvalue()


def load_policy(folder, record):
    """A stored run's policy.pt (acting_state) checked against its digest in `record`, or None if it has none."""
    if POLICY not in record["files"]:
        return None
    import torch
    data = (Path(folder) / POLICY).read_bytes()
    if sha256(data) != record["files"][POLICY]:
        raise CorruptStoredRun(f"{Path(folder) / POLICY}: does not match its digest in {PROVENANCE}")
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)


# ---- write, read, restore ----
def store_run(cfg, src_dir, run, fingerprint, settings_fingerprint, inputs, wall_time_s, backfilled=False):
    """Copy a finished run's FILES from src_dir into the store with its policy.pt (from its checkpoint.pt, if
    src_dir has one), then its provenance.json (last: until it is written the stored run does not count).
    backfilled: the run finished before it was stored, so commit, CPU and date are those at storing. Returns the
    stored run's folder."""
    data = {name: (Path(src_dir) / name).read_bytes() for name in FILES}  # every input read before any write
    policy = policy_bytes(Path(src_dir) / layout.CHECKPOINT)
    if policy is not None:
        data[POLICY] = policy
    dest = run_dir(cfg, *run)
    (dest / PROVENANCE).unlink(missing_ok=True)  # a store entry being replaced is no stored run meanwhile
    if policy is None:
        (dest / POLICY).unlink(missing_ok=True)  # the replaced entry's, of another run
    for name, content in data.items():
        artifacts.write_bytes(dest / name, content)
    record = provenance(cfg, run, fingerprint, settings_fingerprint, inputs, wall_time_s,
                        {name: sha256(content) for name, content in data.items()}, backfilled)
    artifacts.write_text(dest / PROVENANCE, json.dumps(record, indent=2, sort_keys=True) + "\n")
    return dest


def read_provenance(folder):
    """The stored run's provenance after checking every file against its digest; None if the folder holds no
    complete stored run; CorruptStoredRun naming the file otherwise."""
    path = Path(folder) / PROVENANCE
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
        digests = record["files"]
    except (ValueError, KeyError, TypeError):
        raise CorruptStoredRun(f"{path}: unreadable (not the JSON stage 04 writes)") from None
    for name in FILES + tuple(name for name in digests if name not in FILES):  # policy.pt where it was stored
        file = Path(folder) / name
        if not file.exists() or sha256(file.read_bytes()) != digests.get(name):
            raise CorruptStoredRun(f"{file}: missing or does not match its digest in {path.name}")
    return record


def stored(cfg, case, method, k):
    """(folder, provenance) of a stored run, or None; CorruptStoredRun if a stored file does not match."""
    folder = run_dir(cfg, case, method, k)
    record = read_provenance(folder)
    return None if record is None else (folder, record)


def read_files(folder, record):
    """{name: bytes} of a stored run's FILES, each checked against its digest in `record` (its provenance)."""
    data = {name: (Path(folder) / name).read_bytes() for name in FILES}
    for name, content in data.items():
        if sha256(content) != record["files"][name]:
            raise CorruptStoredRun(f"{Path(folder) / name}: does not match its digest in {PROVENANCE}")
    return data


def restore(data, dest, stamp):
    """Write a stored run's files (read_files) into an artifacts run folder as a complete run with fingerprint
    `stamp`: summary.json last (the Makefile's target), after the completion marker."""
    for name in FILES[:-1]:  # with their digests, as stage 04 writes them
        artifacts.write_checked(Path(dest) / name, data[name])
    artifacts.mark_complete(dest, stamp)
    artifacts.write_bytes(Path(dest) / "summary.json", data["summary.json"])


def stored_runs(cfg):
    """[(case, method, k, folder)] of every folder of the store that has a provenance.json, sorted."""
    found = []
    for path in sorted(root(cfg).glob(f"*/*/seed*/{PROVENANCE}")):
        folder = path.parent
        seed = folder.name.removeprefix("seed")
        found.append((folder.parent.parent.name, folder.parent.name, int(seed) if seed.isdigit() else seed, folder))
    return found


def stale_runs(cfg, settings_fingerprint, methods):
    """[(run name, why)] of the stored runs that today's code and settings would not make:
    settings_fingerprint(cfg, case, method, k) is stage 04's settings-and-code fingerprint; methods: the names a
    run's method may have."""
    stale = []
    for case, method, k, folder in stored_runs(cfg):
        name = f"{case}/{method}/seed{k}"
        try:
            record = read_provenance(folder)
        except CorruptStoredRun as e:
            stale.append((name, str(e)))
            continue
        if case not in cfg.cases or method not in methods or not isinstance(k, int):
            stale.append((name, "not a run of today's params.yaml (case, method or seed unknown)"))
        elif record.get("settings_code_fingerprint") != settings_fingerprint(cfg, case, method, k):
            stale.append((name, "made with other settings or code (settings_code_fingerprint differs)"))
    return stale
