"""The run store (mprrl/infra/run_store.py, results_dir/runs): each finished run's tables and provenance, committed with
the results. Stage 05 rebuilds its tables from the store alone byte for byte; stage 04 counts a stored run with
today's fingerprint as done; a stale or altered stored run is told."""
import datetime
import json
import re
import shutil

import pandas as pd
import pytest
import torch

from mprrl.infra import artifacts, numerics, run_store

from mprrl.tools import cluster
from mprrl import methods

from mprrl import config
from mprrl.learners import weights
from conftest import run_stage

CASE = "hexagon"
# What stage 05 computes from the runs' tables alone: rebuilt from the store byte for byte.
TABLES = ["results.csv", "improvement.csv", "diagnostics.csv", "curves.csv", "eval_curves.csv",
          "hexagon_curves.png", "square_curves.png",
          "waypoints.csv", "waypoints_hexagon.png", "waypoints_square.png"]  # the adaptive policy's: policy.pt
# What it draws from the models (remade the same) or from the checkpoints' replay (kept as it is).
KEPT = ["prior_rollouts.csv", "discriminator_on_target.csv", "weights_by_misalignment.csv"]


@pytest.fixture(scope="module")
def stage04():
    return cluster.load_stage()


def smoke_cfg(art, *overrides):
    return config.load("smoke", [f"artifacts_dir={art}", f"results_dir={art / 'results'}", *overrides])


def fake_run(folder, episodes=3):
    """A finished run's three small files (what store_run copies)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "progress.csv").write_text("episode,env_steps,return,success\n" +
                                         "".join(f"{e},{10 * (e + 1)},0.5,0\n" for e in range(episodes)))
    (folder / "eval.csv").write_text("episode,env_steps,eval_success_rate,eval_return\n2,30,0.0,1.5\n")
    (folder / "summary.json").write_text(json.dumps({"episodes": episodes, "wall_time_s": 1.5}) + "\n")
    return folder


# ---- provenance, digests, staleness: no stage runs ----
def test_a_stored_run_records_its_provenance_and_digests(tmp_path, monkeypatch):
    monkeypatch.setenv("MKL_CBWR", "AVX2")
    cfg = smoke_cfg(tmp_path)
    src = fake_run(tmp_path / "rl" / CASE / "sac" / "seed0")
    folder = run_store.store_run(cfg, src, (CASE, "sac", 0), "f" * 64, "s" * 64, {"skills/x.pt": "d" * 64}, 12.5)
    assert folder == tmp_path / "results" / "runs" / CASE / "sac" / "seed0"
    for name in run_store.FILES:
        assert (folder / name).read_bytes() == (src / name).read_bytes()
    record = run_store.read_provenance(folder)
    assert (record["case"], record["method"], record["seed"], record["profile"]) == (CASE, "sac", 0, "smoke")
    assert (record["fingerprint"], record["settings_code_fingerprint"]) == ("f" * 64, "s" * 64)
    assert record["inputs"] == {"skills/x.pt": "d" * 64}
    assert re.fullmatch(r"[0-9a-f]{40}", record["commit"]) and isinstance(record["dirty"], bool)
    assert record["cpu"]["model"]
    assert record["cpu"]["flags"] is None or set(record["cpu"]["flags"]) <= set(run_store.CPU_FLAGS)
    assert record["torch"] == torch.__version__ and record["mkl_available"] == torch.backends.mkl.is_available()
    assert record["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert record["mkl"] is None or "Math Kernel Library" in record["mkl"]
    assert record["env"]["MKL_CBWR"] == "AVX2" and record["numerics"] == numerics.mode()
    assert record["env"].get("ATEN_CPU_CAPABILITY") == numerics.PINS["ATEN_CPU_CAPABILITY"] or numerics.mode() != "pinned"
    assert record["wall_time_s"] == 12.5 and record["backfilled"] is False
    assert datetime.datetime.fromisoformat(record["date"]).tzinfo is not None
    # an altered stored file no longer passes; a folder without provenance.json holds no stored run
    (folder / "eval.csv").write_text("episode,env_steps,eval_success_rate,eval_return\n2,30,1.0,9.9\n")
    with pytest.raises(run_store.CorruptStoredRun, match="eval.csv: missing or does not match its digest"):
        run_store.stored(cfg, CASE, "sac", 0)
    (folder / "provenance.json").unlink()
    assert run_store.stored(cfg, CASE, "sac", 0) is None


def test_a_stored_run_keeps_what_acting_reads_of_its_checkpoint(tmp_path):
    cfg = smoke_cfg(tmp_path)
    src = fake_run(tmp_path / "rl" / CASE / "aspire" / "seed0")
    policy, critic, rule = {"0.weight": torch.randn(4, 3)}, {"q1.0.weight": torch.randn(2, 5)}, {"updates": 7}
    artifacts.save_torch_checked(src / "checkpoint.pt", {"agent": {"policy": policy, "critic": critic}, "rule": rule,
                                                         "buffer": {"data": {"obs": torch.zeros(100, 3)}}})
    folder = run_store.store_run(cfg, src, (CASE, "aspire", 0), "f" * 64, "s" * 64, {}, 1.0)
    record = run_store.read_provenance(folder)
    assert set(record["files"]) == {*run_store.FILES, run_store.POLICY}
    kept = run_store.load_policy(folder, record)
    assert set(kept) == {"agent", "rule"} and set(kept["agent"]) == {"policy"} and kept["rule"] == rule
    assert torch.equal(kept["agent"]["policy"]["0.weight"], policy["0.weight"])
    (folder / run_store.POLICY).write_bytes((folder / run_store.POLICY).read_bytes()[:-1])  # truncated
    with pytest.raises(run_store.CorruptStoredRun, match="policy.pt: missing or does not match its digest"):
        run_store.stored(cfg, CASE, "aspire", 0)
    # stored again from a folder without a checkpoint (a run restored from the store): the old policy.pt goes
    (src / "checkpoint.pt").unlink()
    folder = run_store.store_run(cfg, src, (CASE, "aspire", 0), "f" * 64, "s" * 64, {}, 1.0)
    assert not (folder / run_store.POLICY).exists()
    assert run_store.load_policy(folder, run_store.read_provenance(folder)) is None


def test_stale_stored_runs_are_told(stage04, tmp_path):
    cfg = config.load(overrides=[f"results_dir={tmp_path}"])
    assert run_store.stale_runs(cfg, stage04.settings_fingerprint, methods.RL_METHODS) == []  # an empty store
    src = fake_run(tmp_path / "src")
    for method in ("sac", "spirl"):  # made by today's settings and code
        run_store.store_run(cfg, src, (CASE, method, 0), "f" * 64, stage04.settings_fingerprint(cfg, CASE, method, 0),
                            {}, 1.0)
    assert run_store.stale_runs(cfg, stage04.settings_fingerprint, methods.RL_METHODS) == []
    run_store.store_run(cfg, src, (CASE, "bc_sac", 1), "f" * 64, "0" * 64, {}, 1.0)  # other settings or code
    run_store.store_run(cfg, src, ("moon", "sac", 0), "f" * 64, "0" * 64, {}, 1.0)  # no longer a case
    assert run_store.stale_runs(cfg, stage04.settings_fingerprint, methods.RL_METHODS) == [
        (f"{CASE}/bc_sac/seed1", "made with other settings or code (settings_code_fingerprint differs)"),
        ("moon/sac/seed0", "not a run of today's params.yaml (case, method or seed unknown)")]
    changed = config.load(overrides=[f"results_dir={tmp_path}", "rl.tau=0.01"])  # a run's own setting
    assert {name for name, _ in run_store.stale_runs(changed, stage04.settings_fingerprint, methods.RL_METHODS)} == \
           {f"{CASE}/sac/seed0", f"{CASE}/spirl/seed0", f"{CASE}/bc_sac/seed1", "moon/sac/seed0"}
    not_a_run = config.load(overrides=[f"results_dir={tmp_path}", "plots.dpi=50", "rl.seeds=7"])
    assert len(run_store.stale_runs(not_a_run, stage04.settings_fingerprint, methods.RL_METHODS)) == 2
    (tmp_path / "runs" / CASE / "sac" / "seed0" / "progress.csv").write_text("episode\n0\n")
    assert (f"{CASE}/sac/seed0", f"{tmp_path}/runs/{CASE}/sac/seed0/progress.csv: missing or does not match its "
            f"digest in provenance.json") in run_store.stale_runs(cfg, stage04.settings_fingerprint, methods.RL_METHODS)


# ---- stage 04: a stored run with today's fingerprint is done ----
def stage(script, art, *extra, results=None, check=True):
    results = results or art / "results"
    return run_stage(script, "--profile", "smoke", f"artifacts_dir={art}", f"results_dir={results}", *extra,
                     check=check)


def test_stage04_skips_a_run_the_store_holds_with_todays_fingerprint(stage04, smoke_chain, tmp_path):
    """A grid finished elsewhere: artifacts_dir B has the models but no runs, the store has the run (made in A)."""
    run = ["--case", CASE, "--method", "sac", "--seed", "0"]  # sac reads no model: nothing to copy
    a, b = tmp_path / "a", tmp_path / "b"
    stage("04_train_mprrl.py", a, "rl.episodes=2", *run)
    made, stored = a / f"rl/{CASE}/sac/seed0", a / f"results/runs/{CASE}/sac/seed0"
    out = stage("04_train_mprrl.py", b, "rl.episodes=2", *run, results=a / "results").stdout
    assert "in the run store with today's fingerprint" in out and "episodes, " not in out
    restored = b / f"rl/{CASE}/sac/seed0"
    for name in run_store.FILES + ("fingerprint.txt",):
        assert (restored / name).read_bytes() == (made / name).read_bytes(), name
    assert not (restored / "checkpoint.pt").exists()
    cfg_b = config.load("smoke", [f"artifacts_dir={b}", f"results_dir={a / 'results'}", "rl.episodes=2"])
    assert stage04.is_done(cfg_b, CASE, "sac", 0)  # what the Ray launcher skips by
    out = stage("04_train_mprrl.py", b, "rl.episodes=2", *run, results=a / "results").stdout
    assert "complete and up to date; skipped" in out  # now complete in b itself (make's target exists)

    # another fingerprint is rerun and stored again; --force reruns a stored run
    before = json.loads((stored / "provenance.json").read_text())
    out = stage("04_train_mprrl.py", b, "rl.episodes=2", "rl.tau=0.01", *run, results=a / "results").stdout
    assert "in the run store" not in out and "skipped" not in out
    after = json.loads((stored / "provenance.json").read_text())
    assert after["fingerprint"] != before["fingerprint"] == (made / "fingerprint.txt").read_text()
    assert after["fingerprint"] == (restored / "fingerprint.txt").read_text()
    out = stage("04_train_mprrl.py", b, "rl.episodes=2", "rl.tau=0.01", "--force", *run,
                results=a / "results").stdout
    assert "in the run store" not in out and "2 episodes, " in out

    # a run finished before it was stored (killed between its summary and its copy) is stored on the next call
    shutil.rmtree(a / "results")
    out = stage("04_train_mprrl.py", a, "rl.episodes=2", *run).stdout
    assert "complete and up to date; skipped" in out
    record = run_store.read_provenance(stored)
    assert record["backfilled"] is True and record["fingerprint"] == (made / "fingerprint.txt").read_text()
    assert (stored / "progress.csv").read_bytes() == (made / "progress.csv").read_bytes()


# ---- stage 05 from the store alone ----
def test_stage05_rebuilds_the_tables_from_the_store_alone(smoke_chain, tmp_path):
    """Stage 04's smoke runs -> store; stage 05 on the artifacts without the store, and on the store with stages
    01-03's folders but no run (after a stage 05 that had the runs: a fresh clone of the committed results, whose
    input store gives the demos and models)."""
    src = smoke_chain.upto(5)
    art_only, store_only = tmp_path / "art_only", tmp_path / "store_only"
    shutil.copytree(src, art_only, ignore=lambda d, names: ["runs"] if d == str(src / "results") else [])
    shutil.copytree(src / "results", store_only / "results")
    for stage_dir in ("demos", "skills", "discriminator"):
        shutil.copytree(src / stage_dir, store_only / stage_dir)
    assert (store_only / "results/runs").is_dir() and not (art_only / "results/runs").exists()
    committed = {name: (store_only / "results" / name).read_bytes() for name in TABLES + KEPT}

    stage("05_eval_plots.py", art_only)
    proc = stage("05_eval_plots.py", store_only)
    assert "no complete run of an adaptive-weight method with a checkpoint.pt" in proc.stderr  # a replay figure
    for name in TABLES:
        assert (store_only / "results" / name).read_bytes() == (art_only / "results" / name).read_bytes(), name
    for name in KEPT:  # nothing it cannot rebuild is deleted or changed
        assert (store_only / "results" / name).read_bytes() == committed[name], name
    # the rollout GIFs are redrawn from the store's policy.pt: the same episodes as from the checkpoints, but for
    # the weighted-prior start's rows whose rule is restored with the critic (critic-guided, ASPiRe's; policy.pt
    # keeps no critic) and the oracle weights' (they read the yaw table of stage 03b, not in the input store)
    acting = lambda folder: pd.read_csv(folder / "results/rollouts.csv").set_index(["case", "method"])
    from_checkpoints, from_store = acting(art_only), acting(store_only)
    critic = [m for m in config.load("smoke").rl.methods if methods.METHODS[m].weights in weights.CRITIC_RULES
              and methods.METHODS[m].start == "weighted_prior"]
    assert len(critic) == 2 and all(f"rollout of {CASE}/{m} skipped: its weight rule is restored with the run's "
                                    "critic" in proc.stderr for m in critic)
    assert f"rollout of {CASE}/mprrl_oracle_w_wps skipped: no {store_only}/gates/{CASE}/yaw_oracle.csv (made by " \
           f"03b_check_gates.py" in proc.stderr
    skipped = critic + ["mprrl_oracle_w_wps"]
    assert from_store.equals(from_checkpoints.drop(index=skipped, level="method"))
    assert "rollout_hexagon.gif not remade" not in proc.stderr
    markdown = (store_only / "results/results.md").read_text()
    assert "## Where the runs were made" in markdown and "not in the run store" not in markdown
    n = len(config.load("smoke").rl.methods)  # one group: every smoke run (1 seed), one commit and CPU
    assert f"| {2 * n} | hexagon {n}, square {n} | `" in markdown
    assert "Where a non-target prior alone" in markdown  # the kept prior rollouts still tabled
    assert "not in the run store" in (art_only / "results/results.md").read_text()

    # a stored file altered: one line naming it and how to remake it, nothing written
    results_md = (store_only / "results/results.md").read_bytes()
    eval_csv = store_only / f"results/runs/{CASE}/sac/seed0/eval.csv"
    eval_csv.write_bytes(eval_csv.read_bytes() + b"\n")
    proc = stage("05_eval_plots.py", store_only, check=False)
    assert proc.returncode == 1
    assert f"error: {eval_csv}: missing or does not match its digest in provenance.json" in proc.stderr
    assert f"--case {CASE} --method sac --seed 0" in proc.stderr and "git checkout" in proc.stderr
    assert (store_only / "results/results.md").read_bytes() == results_md
