"""A quiet `make smoke`: no third-party notices at import, the runs of a case in one process with one bar
over them (and the same numbers as each run alone), and a closing summary of each domain's results."""
import json
import subprocess
import sys
import textwrap

import pandas as pd

from mprrl.tools import summary

from mprrl import config
from mprrl.infra.quiet import import_quietly
from conftest import ROOT, run_stage


def test_importing_the_domains_writes_nothing_to_stderr():
    """pybullet's build-time line and Gymnasium-Robotics' Adroit notice are dropped where the kit imports them."""
    proc = subprocess.run([sys.executable, "-c", "import mprrl.domains.peg.domain, mprrl.domains.maze.domain"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-2000:]


def test_import_quietly_drops_only_the_notice(tmp_path, monkeypatch, capfd):
    (tmp_path / "noisy_module.py").write_text(textwrap.dedent("""
        import os, sys
        os.write(2, b"noisy build time: today\\n")   # as C code writes it, below Python's sys.stderr
        print("a real problem", file=sys.stderr)
        VALUE = 3
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = import_quietly("noisy_module", "noisy build time:")
    assert module.VALUE == 3 and capfd.readouterr().err == "a real problem\n"
    assert import_quietly("noisy_module", "noisy build time:") is module  # imported once


def run_files(run_dir):
    """A run's numbers: its tables byte for byte and its summary without the timings."""
    timings = {"wall_time_s", "env_steps_per_s"}
    summary_json = json.loads((run_dir / "summary.json").read_text())
    return ((run_dir / "progress.csv").read_bytes(), (run_dir / "eval.csv").read_bytes(),
            {k: v for k, v in summary_json.items() if k not in timings})


def test_runs_in_one_process_equal_each_run_alone_and_show_run_k_of_n(tmp_path):
    """make smoke's one launch per case (RL_LAUNCH=case) gives the numbers of one launch per run."""
    grid = ["--profile", "smoke", "rl.methods=[sac]", "rl.seeds=2", "--case", "hexagon"]
    together = run_stage("04_train_mprrl.py", *grid, f"artifacts_dir={tmp_path / 'together'}").stdout
    alone = run_stage("04_train_mprrl.py", *grid, f"artifacts_dir={tmp_path / 'alone'}", "--seed", "1").stdout
    assert "run 1 of 2" in together and "run 2 of 2" in together and "run 1 of" not in alone
    for out, art in [(together, "together"), (alone, "alone")]:
        assert f"config: {tmp_path / art / 'rl/hexagon/sac/seed1/config.yaml'}" in out.splitlines()
        assert "# resolved config" not in out  # the whole config only with -v
    run = "rl/hexagon/sac/seed1"
    assert run_files(tmp_path / "together" / run) == run_files(tmp_path / "alone" / run)


def write_gates(results_dir, holds):
    results_dir.mkdir(parents=True)
    pd.DataFrame({"gate": ["g"] * len(holds), "holds": holds}).to_csv(results_dir / "gates.csv", index=False)


def test_summary_names_each_domains_results_and_gates(tmp_path):
    overrides = [f"peg.results_dir={tmp_path / 'peg'}", f"maze.results_dir={tmp_path / 'maze'}"]
    write_gates(tmp_path / "peg", [True, False, True])
    (tmp_path / "peg" / "results.md").write_text("# results\n")
    text = summary.summary("smoke", ["peg", "maze"], overrides, started=0.0)
    assert "wall time" in text and f"peg: {tmp_path / 'peg' / 'results.md'}\n" in text
    assert "2 of 3 gates hold (the failures are expected on the smoke profile's tiny data)" in text
    assert f"{tmp_path / 'maze' / 'results.md'} (missing: 05_eval_plots.py makes it)" in text
    assert f"no gates: {tmp_path / 'maze' / 'gates.csv'} missing" in text
    write_gates(tmp_path / "default", [True, False])
    default = summary.summary("default", ["peg"], [f"peg.results_dir={tmp_path / 'default'}"])
    assert "1 of 2 gates hold:" in default and "expected" not in default  # failing gates count on the full data
    assert config.profile_domains("smoke") == ["peg", "maze"]  # what `make smoke` lists without DOMAIN
