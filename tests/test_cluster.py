"""Stage 04 through Ray (`--launcher ray`, mprrl/tools/cluster.py) on the smoke profile: the runs' files are
byte-identical to the stage run directly, a worker killed with SIGKILL is retried and its run resumes to
the same numbers, a second submission runs nothing, a failed run is listed with its rerun command; and a
corrupt or truncated checkpoint is reported and its run restarted from scratch, never resumed.

One local Ray instance (loopback only) serves the module; the stage's drivers connect with --address."""
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import torch

from mprrl.infra import artifacts

from mprrl.tools import cluster
from conftest import ROOT, isolated_artifacts, run_stage, stage04

CASE = "hexagon"
INPUTS = [f"skills/{CASE}/skill_model.pt", f"discriminator/{CASE}/discriminator.pt",
          f"gates/{CASE}/yaw_oracle.csv"]  # no bc_policy.pt; the yaw table: mprrl_adaptive's w_oracle_agreement
TIMING = {"wall_time_s", "env_steps_per_s"}


@pytest.fixture(scope="module")
def ray_address():
    ray = cluster.start_ray(None)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()
    os.environ.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)


def run_files(run):
    """What a run's numbers are: its tables byte for byte, its summary without the timings."""
    summary = json.loads((run / "summary.json").read_text())
    return {"progress.csv": (run / "progress.csv").read_bytes(), "eval.csv": (run / "eval.csv").read_bytes(),
            "summary": {k: v for k, v in summary.items() if k not in TIMING}}


def file_times(folder):
    return {p: p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


# ---- through Ray: same numbers, idempotent, failures listed ----
GRID = ["rl.methods=[mprrl_adaptive, sac]"]  # one skill-space and one flat method


@pytest.fixture(scope="module")
def ray_grid(smoke_chain, ray_address, tmp_path_factory):
    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path_factory.mktemp("ray_grid"), INPUTS)
    out = stage04(art, "--case", CASE, "--launcher", "ray", "--address", ray_address, overrides=GRID).stdout
    assert "2 runs selected, 0 complete and up to date (skipped), 2 to run" in out
    assert "2 of 2 runs done, 0 failed" in out
    return art


@pytest.mark.parametrize("method", ["mprrl_adaptive", "sac"])
def test_ray_runs_equal_the_stage_run_directly(ray_grid, smoke_chain, tmp_path, method):
    direct = isolated_artifacts(smoke_chain.upto(3.5), tmp_path, INPUTS)
    stage04(direct, "--case", CASE, "--method", method, "--seed", "0")
    run = f"rl/{CASE}/{method}/seed0"
    assert run_files(ray_grid / run) == run_files(direct / run)
    assert (ray_grid / f"logs/rl/{CASE}.{method}.seed0.log").exists()


def test_second_submission_runs_nothing_and_a_failed_run_is_listed(ray_grid, ray_address):
    before = file_times(ray_grid / "rl")
    ray_args = ["--case", CASE, "--launcher", "ray", "--address", ray_address]
    out = stage04(ray_grid, *ray_args, overrides=GRID).stdout
    assert "2 runs selected, 2 complete and up to date (skipped), 0 to run" in out
    assert file_times(ray_grid / "rl") == before

    # bc_sac's BC policy is missing: the stage checks every selected run's inputs first and writes nothing
    grid = ["rl.methods=[mprrl_adaptive, sac, bc_sac]"]
    missing = ray_grid / f"skills/{CASE}/bc_policy.pt"
    proc = stage04(ray_grid, *ray_args, overrides=grid, check=False)
    assert proc.returncode != 0 and f"missing input artifact: {missing}" in proc.stdout + proc.stderr
    assert file_times(ray_grid / "rl") == before

    # an unreadable BC policy fails inside its run: the complete ones are still skipped, the error is listed
    missing.parent.mkdir(parents=True, exist_ok=True)
    artifacts.write_checked(missing, b"not a torch file")  # its digest matches: only torch.load, in the run, fails
    proc = stage04(ray_grid, *ray_args, overrides=grid, check=False)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "3 runs selected, 2 complete and up to date (skipped), 1 to run" in proc.stdout
    assert f"FAILED {CASE}/bc_sac/seed0: " in proc.stdout
    rerun = re.search(r"rerun: (.*)", proc.stdout).group(1)
    assert rerun.endswith(f"04_train_mprrl.py --profile smoke artifacts_dir={ray_grid} "
                          f"results_dir={ray_grid / 'results'} 'rl.methods=[mprrl_adaptive, sac, bc_sac]' "
                          f"--case {CASE} --method bc_sac --seed 0")
    assert {k: v for k, v in file_times(ray_grid / "rl").items() if "bc_sac" not in str(k)} == before
    missing.unlink()


def test_killed_worker_is_retried_and_its_run_resumes_to_the_same_numbers(smoke_chain, ray_address, tmp_path):
    overrides = ["rl.episodes=8"]  # long enough to be killed in the middle (a checkpoint every episode)
    args = ["--case", CASE, "--method", "sac", "--seed", "0"]
    direct = isolated_artifacts(smoke_chain.upto(3.5), tmp_path / "direct", INPUTS)
    stage04(direct, *args, overrides=overrides)

    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path / "ray", INPUTS)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    driver = subprocess.Popen([sys.executable, str(ROOT / "04_train_mprrl.py"), "--profile", "smoke",
                               f"artifacts_dir={art}", f"results_dir={art / 'results'}", *overrides, *args,
                               "--launcher", "ray", "--address", ray_address], cwd=ROOT, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    progress, log = art / f"rl/{CASE}/sac/seed0/progress.csv", art / f"logs/rl/{CASE}.sac.seed0.log"
    deadline = time.monotonic() + 300
    while not (progress.exists() and len(progress.read_text().splitlines()) > 2):  # 2 episodes checkpointed
        assert driver.poll() is None and time.monotonic() < deadline, driver.communicate()[0]
        time.sleep(0.05)
    os.kill(int(re.search(r"pid (\d+)", log.read_text()).group(1)), signal.SIGKILL)  # the task's worker
    out = driver.communicate(timeout=300)[0]
    assert driver.returncode == 0, out
    assert "1 of 1 runs done, 0 failed" in out
    text = log.read_text()
    assert text.count("=== ") == 2  # the killed attempt and Ray's retry
    resumed = int(re.search(r"resuming from checkpoint at episode (\d+)", text).group(1))
    assert 2 <= resumed < 8
    run = f"rl/{CASE}/sac/seed0"
    assert run_files(art / run) == run_files(direct / run)
    stored = art / f"results/runs/{CASE}/sac/seed0"  # the retried run is in the run store, as the direct one
    assert run_files(stored) == run_files(direct / f"results/runs/{CASE}/sac/seed0") == run_files(art / run)
    fingerprint = (art / run / "fingerprint.txt").read_text()
    assert json.loads((stored / "provenance.json").read_text())["fingerprint"] == fingerprint


# ---- checkpoint integrity (both launchers: it lives in train_run) ----
def test_checked_torch_file_refuses_what_torch_load_would_take(tmp_path):
    path, x = tmp_path / "c.pt", torch.arange(1000, dtype=torch.float32)
    artifacts.save_torch_checked(path, {"x": x})
    assert torch.equal(artifacts.load_torch_checked(path)["x"], x)
    data = bytearray(path.read_bytes())
    at = bytes(data).find(x.numpy().tobytes()[2000:2016])
    assert at > 0
    data[at] ^= 0x40  # one flipped bit inside the tensor's bytes
    path.write_bytes(bytes(data))
    loaded = torch.load(path, weights_only=False)["x"]  # torch itself reads it without complaint ...
    assert not torch.equal(loaded, x)
    with pytest.raises(artifacts.CorruptArtifact, match="do not match"):  # ... the digest does not
        artifacts.load_torch_checked(path)
    artifacts.save_torch_checked(path, {"x": x})
    artifacts.digest_path(path).unlink()
    with pytest.raises(artifacts.CorruptArtifact, match="no digest"):
        artifacts.load_torch_checked(path)


STOPPED = ["rl.episodes=4"], ["--case", CASE, "--method", "mprrl_adaptive", "--seed", "0"]


@pytest.fixture(scope="module")
def uninterrupted(smoke_chain, tmp_path_factory):
    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path_factory.mktemp("uninterrupted"), INPUTS)
    overrides, args = STOPPED
    stage04(art, *args, overrides=overrides)
    return run_files(art / f"rl/{CASE}/mprrl_adaptive/seed0")


@pytest.mark.parametrize("damage", ["corrupt", "truncated"])
def test_bad_checkpoint_is_reported_and_the_run_restarts_from_scratch(smoke_chain, uninterrupted, tmp_path,
                                                                       damage):
    overrides, args = STOPPED
    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path, INPUTS)
    run = art / f"rl/{CASE}/mprrl_adaptive/seed0"
    stage04(art, *args, "--stop-after-episodes", "2", overrides=overrides)
    ckpt = run / "checkpoint.pt"
    data = bytearray(ckpt.read_bytes())
    if damage == "corrupt":
        data[len(data) // 2] ^= 0xFF
    else:
        del data[len(data) // 2:]
    ckpt.write_bytes(bytes(data))
    out = stage04(art, *args, overrides=overrides).stdout
    assert f"warning: [{CASE}/mprrl_adaptive/seed0] {ckpt}: contents do not match checkpoint.pt.sha256 " \
           f"(truncated or corrupt); starting afresh from episode 0" in out
    assert "resuming" not in out
    assert run_files(run) == uninterrupted  # restarted at episode 0: the uninterrupted run's numbers
