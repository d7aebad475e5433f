"""Nothing lost, nothing overwritten: a scratch run writes its results beside its artifacts, a truncated artifact
is named and remade (never taken for complete), a finished run outlives a corrupt input, a bad maze is refused at
config time, and every file a fingerprint hashes exists."""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mprrl import domains
from mprrl.infra import artifacts
from mprrl import config
from conftest import ROOT, STAGES, identical, run_stage


def truncate(path):
    """Half a file, its digest left as it was (a copy or a write that died midway)."""
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def copy_artifact(src, dst, rel):
    """Copy src/rel to dst/rel with its digest (where it has one)."""
    (dst / rel).parent.mkdir(parents=True, exist_ok=True)
    for name in (rel, f"{rel}.sha256"):
        if (src / name).exists():
            shutil.copy(src / name, dst / name)
    return rel


def file_bytes(folder):
    """{relative path: bytes} of every file under `folder` (nothing when it does not exist)."""
    folder = Path(folder)
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def file_times(folder):
    folder = Path(folder)
    return {p: p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line_error(proc, *names):
    """The stage failed (exit 1) with one line, no traceback, naming each of `names`."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert all(name in lines[-1] for name in names), lines[-1]
    return lines[-1]


# ---- 1. a scratch artifacts_dir takes the results with it ----------------------------------------
@pytest.mark.parametrize("domain", domains.DOMAINS)
def test_results_follow_a_scratch_artifacts_dir(domain):
    default = config.load("default", [f"domain={domain}"])
    assert default.results_dir == f"results/{domain}"  # only the defaults write into results/
    assert config.load("default", [f"domain={domain}", "artifacts_dir=/tmp/x"]).results_dir == "/tmp/x/results"
    assert config.load("default", [f"domain={domain}", f"{domain}.artifacts_dir=/tmp/x"]).results_dir == \
        "/tmp/x/results"
    both = config.load("default", [f"domain={domain}", "artifacts_dir=/tmp/x", "results_dir=/tmp/r"])
    assert both.results_dir == "/tmp/r"
    smoke = config.load("smoke", [f"domain={domain}"])  # a profile that sets both keeps its own
    assert smoke.results_dir == f"artifacts_smoke/{domain}/results"
    assert config.load("smoke", [f"domain={domain}", "artifacts_dir=/tmp/x"]).results_dir == "/tmp/x/results"


@pytest.mark.parametrize("stage", [3.5, 5])
def test_a_scratch_run_of_stages_03b_and_05_writes_under_its_artifacts_dir(smoke_chain, tmp_path, stage):
    src = smoke_chain.upto(stage - 1 if stage == 5 else 3)
    art = tmp_path / "art"
    shutil.copytree(src, art, ignore=shutil.ignore_patterns("results", *(["rl"] if stage == 3.5 else [])))
    overrides = [f"artifacts_dir={art}"]  # no results_dir: the profile's is artifacts_smoke/peg/results
    assert config.load("smoke", overrides).results_dir == str(art / "results")  # checked before the stage writes
    guarded = [ROOT / "results", ROOT / config.load("smoke").results_dir]
    before = [file_times(folder) for folder in guarded]
    run_stage(STAGES[stage], "--profile", "smoke", *overrides)
    made = "gates.md" if stage == 3.5 else "results.md"
    assert (art / "results" / made).exists() and (art / "results" / "config.yaml").exists()
    assert [file_times(folder) for folder in guarded] == before


# ---- 2. corrupt or truncated artifacts: named, remade, never taken for complete -----------------
def test_a_truncated_demo_file_is_named_by_stage_02_and_recollected_by_stage_01(smoke_chain, tmp_path):
    shutil.copytree(smoke_chain.upto(1) / "demos", tmp_path / "demos")
    demo = tmp_path / "demos" / "circle.npz"
    original = demo.read_bytes()
    truncate(demo)
    args = ["--profile", "smoke", f"artifacts_dir={tmp_path}"]
    proc = run_stage(STAGES[2], *args, "--case", "hexagon", check=False)
    line = one_line_error(proc, str(demo), "01_collect_demos.py", "corrupt")
    assert f"python 01_collect_demos.py --profile smoke artifacts_dir={tmp_path}" in line  # the remake command
    assert not (tmp_path / "skills").exists()  # nothing written first
    out = run_stage(STAGES[1], *args, "--task", "circle").stdout
    assert "[circle] complete" not in out and "[circle] 4 demos kept" in out
    assert "[probe_circle] complete, skipped" in out
    assert demo.read_bytes() == original and artifacts.is_intact(demo)  # recollected to the same bytes


def test_a_truncated_skill_model_is_not_up_to_date(smoke_chain, tmp_path):
    src = smoke_chain.upto(2)
    for folder in ("demos", "skills"):
        shutil.copytree(src / folder, tmp_path / folder)
    model = tmp_path / "skills" / "hexagon" / "skill_model.pt"
    truncate(model)
    out = run_stage(STAGES[2], "--profile", "smoke", f"artifacts_dir={tmp_path}", "--case", "hexagon").stdout
    assert "[hexagon] up to date" not in out and "[oracle_hexagon] up to date" in out
    assert artifacts.is_intact(model) and identical(model, src / "skills" / "hexagon" / "skill_model.pt")


def test_a_truncated_input_is_named_when_stage_04_loads_it(smoke_chain, tmp_path):
    """Stage 04 stops with one line naming the model, before writing anything."""
    rel = copy_artifact(smoke_chain.upto(2), tmp_path, "skills/hexagon/skill_model.pt")
    truncate(tmp_path / rel)
    proc = run_stage(STAGES[4], "--profile", "smoke", f"artifacts_dir={tmp_path}", "--case", "hexagon",
                     "--method", "spirl", "--seed", "0", check=False)
    one_line_error(proc, str(tmp_path / rel), "02_train_vae_priors.py", "python 02_train_vae_priors.py")
    assert not (tmp_path / "rl").exists()


def finished_spirl_run(smoke_chain, tmp_path):
    """A finished 2-episode spirl run under tmp_path (its own copy of the skill model): (model, args, run dir)."""
    rel = copy_artifact(smoke_chain.upto(2), tmp_path, "skills/hexagon/skill_model.pt")
    args = ["--profile", "smoke", f"artifacts_dir={tmp_path}", "rl.episodes=2", "--case", "hexagon",
            "--method", "spirl", "--seed", "0"]
    run_stage(STAGES[4], *args)
    return tmp_path / rel, args, tmp_path / "rl" / "hexagon" / "spirl" / "seed0"


def test_a_finished_run_is_kept_when_an_input_of_its_rerun_is_corrupt(smoke_chain, tmp_path):
    model, args, run = finished_spirl_run(smoke_chain, tmp_path)
    finished = file_bytes(run)
    assert {"summary.json", "checkpoint.pt"} <= {p.name for p in finished}
    truncate(model)
    for extra in ([], ["--force"]):  # a stale run and a forced one alike
        proc = run_stage(STAGES[4], *args, *extra, check=False)
        one_line_error(proc, str(model), "02_train_vae_priors.py")
        assert file_bytes(run) == finished  # nothing deleted, nothing rewritten


def test_a_finished_run_with_a_corrupt_checkpoint_is_never_trusted(smoke_chain, tmp_path):
    """The run store holds the finished run: its tables come back from there, the bad checkpoint goes. Without
    the store the run is trained again, to the same numbers."""
    _, args, run = finished_spirl_run(smoke_chain, tmp_path)
    progress = (run / "progress.csv").read_bytes()
    truncate(run / "checkpoint.pt")
    out = run_stage(STAGES[4], *args).stdout
    assert "in the run store" in out and not (run / "checkpoint.pt").exists()
    assert (run / "progress.csv").read_bytes() == progress and artifacts.is_intact(run / "progress.csv")
    shutil.rmtree(tmp_path / "results" / "runs")
    run_stage(STAGES[4], *args, "--force")
    truncate(run / "checkpoint.pt")
    shutil.rmtree(tmp_path / "results" / "runs")
    out = run_stage(STAGES[4], *args).stdout
    assert "skipped" not in out and "resuming" not in out
    assert (run / "progress.csv").read_bytes() == progress
    assert all(artifacts.is_intact(run / name) for name in ("checkpoint.pt", "progress.csv", "eval.csv"))


def test_stage_01_recollects_a_task_whose_stats_file_is_corrupt(smoke_chain, tmp_path):
    shutil.copytree(smoke_chain.upto(1) / "demos", tmp_path / "demos")
    stats = tmp_path / "demos" / "probe_square.json"
    original = stats.read_bytes()
    stats.write_bytes(original + b" ")  # still valid json, but not what stage 01 wrote
    out = run_stage(STAGES[1], "--profile", "smoke", f"artifacts_dir={tmp_path}", "--task", "square").stdout
    assert "[square] complete, skipped" in out and "[probe_square] complete" not in out
    remade = json.loads(stats.read_text())
    assert artifacts.is_intact(stats) and remade.pop("seconds") > 0
    assert remade == {k: v for k, v in json.loads(original).items() if k != "seconds"}  # the same episodes again


# ---- 3. validation before any write -----------------------------------------------------------
BAD_GEOMETRY = {  # override -> what the message says
    "env.wall_columns=[4,10]": "wall column 10 is not inside the outer walls",
    "env.goal_cell=[3,7]": "goal cell (3, 7) is a wall cell",
    "env.start_column=3": "start cell (3, 3) is a wall cell",   # row 3 of column 3 is a fin
    "env.gate_rows=[2,6]": "gate row 6 is not inside the outer walls",
}
OTHER_CONSTRAINTS = {  # (domain, override) -> what the message says
    ("maze", "env.fins=[[3,4]]"): "fin (3, 4) is not a room cell",
    ("maze", "env.layouts.A=[0,0,1,0]"): "maze A: no way to the goal",
    ("peg", "env.success_depth=0.05"): "env.success_depth (0.05) is deeper than env.hole_depth",
}


@pytest.mark.parametrize("override", BAD_GEOMETRY)
def test_a_bad_maze_geometry_exits_2_before_any_write(tmp_path, override):
    art = tmp_path / "art"
    proc = run_stage(STAGES[1], "--profile", "smoke", "domain=maze", f"artifacts_dir={art}", f"maze.{override}",
                     check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert "config error" in proc.stderr and BAD_GEOMETRY[override] in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("domain,override", OTHER_CONSTRAINTS)
def test_every_domains_constraints_across_keys_are_checked_at_config_time(domain, override):
    with pytest.raises(config.ConfigError, match=re.escape(OTHER_CONSTRAINTS[domain, override])):
        config.load("smoke", [f"domain={domain}", override])


def test_the_default_geometries_pass_their_checks():
    for profile in ("default", "smoke", "v1", "v2"):
        for domain in domains.DOMAINS:
            config.load(profile, [f"domain={domain}"])


@pytest.mark.skipif(shutil.which("make") is None or not (ROOT / ".venv" / "bin" / "python").exists(),
                    reason="needs make and the kit's .venv")
@pytest.mark.parametrize("goal", ["gates", "rl", "all"])
def test_make_with_an_unknown_domain_stops_with_the_config_error(goal):
    proc = subprocess.run(["make", "--no-print-directory", "-n", goal, "DOMAIN=mazes"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "config error" in proc.stderr and "got 'mazes'" in proc.stderr, proc.stderr
    assert not re.search(r"(^|\s)/(gates\.md|skills|discriminator|rl|results\.md)", proc.stdout), proc.stdout


# ---- 4. every file a fingerprint hashes exists ---------------------------------------------------
# Runs a script until its first fingerprint, prints the files that fingerprint hashes and stops (exit 0). SB3
# (bench/peer_sb3.py) is stood in for where it is not installed: nothing of it runs before the fingerprint.
TRACER = """
import json, runpy, sys, types
try:
    import stable_baselines3
except ImportError:
    stub = {name: types.ModuleType(name) for name in
            ("stable_baselines3", "stable_baselines3.common", "stable_baselines3.common.callbacks")}
    stub["stable_baselines3"].__version__, stub["stable_baselines3"].SAC = "absent", None
    stub["stable_baselines3.common.callbacks"].BaseCallback = object
    sys.modules.update(stub)
from mprrl.infra import artifacts
real = artifacts.fingerprint
def traced(settings, files=()):
    files = [str(f) for f in files]
    real(settings, files)  # exits naming a file that does not exist
    print("HASHED " + json.dumps(files))
    sys.exit(0)
artifacts.fingerprint = traced
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""
FINGERPRINTING = {  # script -> its arguments beyond the config (a cheap selection that reaches a fingerprint)
    STAGES[1]: [], STAGES[2]: [], STAGES[3]: [], STAGES[4]: ["--method", "sac", "--seed", "0"],
    "bench/peer_sb3.py": ["--seed", "0"],
}
# Each domain where the list depends on it (its CODE, its domain.py); the peer runs the registered peg env.
RUNS = [(script, domain) for script in FINGERPRINTING for domain in domains.DOMAINS
        if not (script in (STAGES[2], "bench/peer_sb3.py") and domain != "peg")]


def test_every_script_that_fingerprints_is_traced():
    scripts = [p for p in [*ROOT.glob("*.py"), *(ROOT / "bench").glob("*.py")]
               if "fingerprint(" in p.read_text()]
    assert sorted(str(p.relative_to(ROOT)) for p in scripts) == sorted(FINGERPRINTING)


@pytest.mark.parametrize("script,domain", RUNS)
def test_every_file_a_fingerprint_hashes_exists(tmp_path, script, domain):
    overrides = [f"domain={domain}", f"artifacts_dir={tmp_path}"]
    cfg = config.load("smoke", overrides)
    for task in domains.tasks(cfg):  # stand-in demos: stages 02 and 03 check them before their fingerprint
        for name in (task, f"probe_{task}"):
            artifacts.save_npz(tmp_path / "demos" / f"{name}.npz", x=np.zeros(1))
    case = ["--case", next(iter(cfg.cases))] if script in (STAGES[4], "bench/peer_sb3.py") else []
    proc = subprocess.run([sys.executable, "-c", TRACER, str(ROOT / script), "--profile", "smoke", *overrides,
                           *case, *FINGERPRINTING[script]], cwd=ROOT, capture_output=True, text=True, timeout=300)
    hashed = [line for line in proc.stdout.splitlines() if line.startswith("HASHED ")]
    assert proc.returncode == 0 and len(hashed) == 1, proc.stdout[-2000:] + proc.stderr[-3000:]
    files = [Path(f) for f in json.loads(hashed[0].removeprefix("HASHED "))]
    assert ROOT / script in files  # the script's own code
    code = [f for f in files if tmp_path not in f.parents]
    assert len(code) >= 2 and all(f.is_file() for f in code), code


def test_a_fingerprint_of_a_moved_file_names_it(tmp_path):
    with pytest.raises(SystemExit, match="common/env.py, which does not exist"):
        artifacts.fingerprint({}, [tmp_path / "common" / "env.py"])
