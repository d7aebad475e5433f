"""The input store (mprrl/infra/input_store.py, results_dir/inputs): stages 01-03's finished folders, committed so that a
grid spanning sittings reads the same models. A finished folder is stored once and again only when it changed; a
restore writes what artifacts_dir lacks, byte for byte, never over a finished folder, and nothing at all from a
corrupt store; the stages then skip the restored models by their own fingerprints."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, run_stage, store_record
from mprrl.infra import artifacts, input_store
from mprrl import config


def cfg_of(art, results):
    return config.load("smoke", [f"artifacts_dir={art}", f"results_dir={results}"])


def fake_model(folder, weights=b"weights", stamp="stamp-1"):
    """A model folder as stages 02 and 03 leave it: files with digests, a figure without, the fingerprint last."""
    artifacts.write_checked(folder / "skill_model.pt", weights)
    artifacts.write_bytes(folder / "losses.png", b"png")
    artifacts.mark_complete(folder, stamp)


def fake_artifacts(art):
    fake_model(art / "skills/hexagon")
    fake_model(art / "skills/oracle_hexagon", b"other weights")
    artifacts.write_bytes(art / "skills/metrics.csv", b"model,value\n")
    artifacts.write_checked(art / "demos/circle.npz", b"demos")
    artifacts.write_bytes(art / "demos/summary.csv", b"task,demos\n")
    artifacts.write_checked(art / "discriminator/hexagon/discriminator.pt", b"unfinished: no fingerprint yet")


def tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
            and not p.name.startswith(".")}


def test_save_stores_each_finished_folder_once_with_a_manifest(tmp_path):
    art, cfg = tmp_path / "art", cfg_of(tmp_path / "art", tmp_path / "results")
    fake_artifacts(art)
    artifacts.write_bytes(art / "skills/square/skill_model.pt", b"no digest beside it yet, no fingerprint")
    saved = input_store.save(cfg)
    assert saved == ["demos", "skills/hexagon", "skills/oracle_hexagon", "skills"]  # models before their table
    store = tmp_path / "results/inputs"
    manifest = json.loads((store / "skills/hexagon/manifest.json").read_text())
    assert manifest["folder"] == "skills/hexagon" and manifest["commit"]
    assert set(manifest["files"]) == {"skill_model.pt", "skill_model.pt.sha256", "losses.png", "fingerprint.txt"}
    assert (store / "skills/hexagon/skill_model.pt").read_bytes() == b"weights"
    assert not (store / "discriminator/hexagon").exists() and not (store / "skills/square").exists()

    assert input_store.save(cfg) == []  # nothing changed: nothing written
    fake_model(art / "skills/hexagon", b"retrained", "stamp-2")
    (art / "skills/hexagon/losses.png").unlink()
    assert input_store.save(cfg) == ["skills/hexagon"]
    assert (store / "skills/hexagon/skill_model.pt").read_bytes() == b"retrained"
    assert not (store / "skills/hexagon/losses.png").exists()  # a file the folder no longer has goes

    (art / "skills/oracle_hexagon/skill_model.pt").write_bytes(b"altered beside its digest")
    assert input_store.save(cfg) == []  # a folder that fails its digests is not finished: the copy stays
    assert (store / "skills/oracle_hexagon/skill_model.pt").read_bytes() == b"other weights"


def test_restore_writes_what_artifacts_lack_dated_at_the_epoch_and_nothing_over_a_finished_folder(tmp_path):
    src, dst, results = tmp_path / "src", tmp_path / "dst", tmp_path / "results"
    fake_artifacts(src)
    input_store.save(cfg_of(src, results))
    fake_model(dst / "skills/oracle_hexagon", b"made here")  # finished in dst already
    restored = input_store.restore(cfg_of(dst, results))
    assert restored == ["demos", "skills/hexagon", "skills"]
    for rel in ("demos", "skills/hexagon"):
        assert tree(dst / rel) == tree(src / rel)
        assert {os.stat(p).st_mtime for p in (dst / rel).iterdir() if p.is_file()} == {0}  # make asks the stage
    assert (dst / "skills/oracle_hexagon/skill_model.pt").read_bytes() == b"made here"
    assert input_store.restore(cfg_of(dst, results)) == []


def test_stage_03bs_tables_are_stored_when_each_has_its_digest_and_restored_before_the_stamp(tmp_path):
    """The tables stage 03b leaves for stage 04 (the peg's yaw oracle) have no fingerprint: a case folder counts as
    finished when every file has its digest beside it, and make's stamp `done` comes after the case folders."""
    src, dst, results = tmp_path / "src", tmp_path / "dst", tmp_path / "results"
    artifacts.write_checked(src / "gates/square/yaw_oracle.csv", b"case,bin\n")
    artifacts.write_bytes(src / "gates/hexagon/yaw_oracle.csv", b"no digest beside it: not finished")
    artifacts.write_bytes(src / "gates/done", b"")
    assert input_store.save(cfg_of(src, results)) == ["gates/square", "gates"]
    assert input_store.restore(cfg_of(dst, results)) == ["gates/square", "gates"]
    assert tree(dst) == {k: v for k, v in tree(src).items() if not k.startswith("gates/hexagon")}
    assert os.stat(dst / "gates/done").st_mtime == 0  # make still runs 03b after a restore
    (src / "gates/square/yaw_oracle.csv").write_bytes(b"altered beside its digest")
    assert input_store.save(cfg_of(src, results)) == []


def test_a_corrupt_store_is_named_and_nothing_is_restored(tmp_path):
    src, dst, results = tmp_path / "src", tmp_path / "dst", tmp_path / "results"
    fake_artifacts(src)
    input_store.save(cfg_of(src, results))
    bad = results / "inputs/skills/oracle_hexagon/skill_model.pt"
    bad.write_bytes(b"bit rot")
    args = ["--profile", "smoke", f"artifacts_dir={dst}", f"results_dir={results}"]
    proc = subprocess.run([sys.executable, "-m", "mprrl.tools.inputs", "restore", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert f"error: {bad}: missing or does not match its digest in manifest.json" in proc.stderr
    assert tree(dst) == {}  # not even the intact folders before it
    proc = subprocess.run([sys.executable, "-m", "mprrl.tools.inputs", "restor", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "save|restore" in proc.stderr


def test_the_stages_skip_restored_models_by_their_own_fingerprints(smoke_chain, tmp_path):
    """Stages 01-03's smoke outputs saved, restored into an empty artifacts dir (a fresh clone of the committed
    store), then each stage finds every folder up to date and leaves it as restored."""
    src = smoke_chain.upto(3)
    results = tmp_path / "results"
    for action, art in (("save", src), ("restore", tmp_path / "art")):
        proc = subprocess.run([sys.executable, "-m", "mprrl.tools.inputs", action, "--profile", "smoke",
                               f"artifacts_dir={art}", f"results_dir={results}"], cwd=ROOT, capture_output=True,
                              text=True, timeout=300, check=True)
        assert f"input store, {action} (" in proc.stdout and "skills/hexagon" in proc.stdout
    art = tmp_path / "art"
    restored = tree(art)
    assert restored == {k: v for k, v in tree(src).items() if k.split("/")[0] in input_store.STAGE_MARKERS}
    args = ["--profile", "smoke", f"artifacts_dir={art}", f"results_dir={results}"]
    models = [d for d in (art / "skills").iterdir() if d.is_dir()] + [d for d in (art / "discriminator").iterdir()
                                                                      if d.is_dir()]
    out = run_stage("02_train_vae_priors.py", *args).stdout + run_stage("03_train_discriminator.py", *args).stdout
    for model in models:
        assert f"[{model.name}] up to date" in out, model.name
    models_and_tables = {k: v for k, v in restored.items() if not k.endswith("config.yaml")}  # (the stage's own run)
    assert {k: v for k, v in tree(art).items() if k in models_and_tables} == models_and_tables
    assert os.stat(art / "skills/hexagon/skill_model.pt").st_mtime == 0


@pytest.mark.parametrize("goal", ["gates", "rl", "plots", "skills"])
def test_the_makefiles_goals_restore_first_and_a_dry_run_writes_nothing(goal):
    def files():
        return sorted(ROOT.glob("artifacts_smoke/**/*"))
    before = files()
    out = subprocess.run(["make", "-n", goal, "PROFILE=smoke"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and "-m mprrl.tools.inputs restore --profile smoke" in out.stdout, out.stdout
    assert files() == before


def test_a_fresh_clones_make_runs_the_gates_though_its_committed_gates_md_is_newer(tmp_path):
    """Stage 04 reads tables stage 03b writes under artifacts/ (the peg's yaw oracle): with every input restored
    and up to date and the committed gates.md newest of all, make must still run 03b once in a new artifacts/."""
    art, results = tmp_path / "art", tmp_path / "results"
    cfg = cfg_of(art, results)
    made = [art / "demos/summary.csv", art / "skills/metrics.csv", art / "discriminator/metrics.csv",
            results / "gates.md"] + [art / "skills" / case / "fingerprint.txt" for case in config.model_cases(cfg)]
    future = os.stat(ROOT / "params.yaml").st_mtime + 3600  # newer than every code file make compares
    for path in made:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("x")
        os.utime(path, (future, future))
    def dry_run():
        out = subprocess.run(["make", "--no-print-directory", "-n", "stage-gates", "PROFILE=smoke",
                              f"ARGS=artifacts_dir={art} results_dir={results}"], cwd=ROOT, capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return out.stdout
    planned = dry_run()
    assert "03b_check_gates.py" in planned and "02_train_vae_priors.py" not in planned
    stamp = art / "gates/done"
    stamp.parent.mkdir()
    stamp.touch()
    os.utime(stamp, (future + 1, future + 1))
    assert "03b_check_gates.py" not in dry_run()


# ---- the committed store is what today's code would make ----
# Runs a stage with its skip test traced: each folder it checks prints whether its fingerprint and digests agree,
# and none is retrained (the skip test answers yes). Stage 01's demos carry their fingerprint in each task's json.
FRESHNESS = """
import runpy, sys
sys.path.insert(0, sys.argv[1])
STAGE = sys.argv[2]
from mprrl.infra import artifacts
real_up_to_date, real_fingerprint = artifacts.is_up_to_date, artifacts.fingerprint
def up_to_date(folder, stamp):
    print(f"FOLDER {folder} {real_up_to_date(folder, stamp)}")
    return True
def fingerprint(settings, files=()):
    stamp = real_fingerprint(settings, files)
    print(f"STAMP {stamp}")
    if STAGE.endswith("01_collect_demos.py"):  # its stamp is all this test reads: collect nothing
        sys.exit(0)
    return stamp
artifacts.is_up_to_date, artifacts.fingerprint = up_to_date, fingerprint
sys.argv = sys.argv[2:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""
COMMITTED = [d for d in ("peg", "maze") if (ROOT / "results" / d / "inputs").is_dir()]


@pytest.mark.parametrize("domain", COMMITTED)
def test_the_committed_inputs_are_up_to_date_with_todays_code(domain, tmp_path):
    """A code change that a model's fingerprint hashes (e.g. mprrl/learners/rollout.py for the peg's restarts) makes a
    fresh clone retrain every model the grid reads, for hours, and the committed runs then read other files: such a
    change is made with the models remade and stored, or not at all; or the store is declared a record of the
    commit that made it (results/<domain>/record.json), and then every folder of it is stale."""
    overrides = ["--profile", "default", f"domain={domain}", f"artifacts_dir={tmp_path}",
                 f"results_dir={ROOT / 'results' / domain}"]
    subprocess.run([sys.executable, "-m", "mprrl.tools.inputs", "restore", *overrides], cwd=ROOT, check=True,
                   capture_output=True, env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    stale, checked = [], 0
    for stage in ("01_collect_demos.py", "02_train_vae_priors.py", "03_train_discriminator.py"):
        proc = subprocess.run([sys.executable, "-c", FRESHNESS, str(ROOT), stage, *overrides], cwd=ROOT,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
        lines = proc.stdout.splitlines()
        if stage.startswith("01"):
            stamp = next(line.split()[1] for line in lines if line.startswith("STAMP "))
            demos = sorted((tmp_path / "demos").glob("*.json"))
            assert demos
            checked += len(demos)
            stale += [p.name for p in demos if json.loads(p.read_text())["fingerprint"] != stamp]
            continue
        folders = [line.split()[1:] for line in lines if line.startswith("FOLDER ")]
        assert folders, proc.stdout[-2000:]
        checked += len(folders)
        stale += [str(Path(folder).relative_to(tmp_path)) for folder, fresh in folders if fresh != "True"]
    if store_record(domain):  # a record of an earlier commit (results/<domain>/record.json): stale as a whole
        assert len(stale) == checked > 0, f"results/{domain}/inputs: some folders are today's"
        return
    assert not stale, f"stale in results/{domain}/inputs under today's code: {stale}"
