"""The command line of every stage: dotted overrides anywhere among the options, and a stage that
fails on a missing input writes nothing."""
import importlib.util
import subprocess
import sys

import pytest

from mprrl.infra import artifacts

from mprrl import config
from conftest import ROOT, STAGES, run_stage


def load_script(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def orderings(options, overrides):
    """The same arguments in several orders: overrides first, last, and in groups between options."""
    return [options + overrides, overrides + options,
            options[:2] + overrides[:1] + options[2:] + overrides[1:],   # the example
            overrides[:1] + options[:2] + overrides[1:2] + options[2:] + overrides[2:]]


def test_overrides_anywhere_parse_the_same():
    stage04 = load_script(ROOT / STAGES[4])  # its parser is module-level; main() is not run
    options = ["--profile", "smoke", "--case", "hexagon", "--seed", "0", "--list-runs"]
    overrides = ["artifacts_dir=/tmp/a", "rl.episodes=16", "seed=3"]
    parsed = [vars(stage04.parser.parse_args(argv)) for argv in orderings(options, overrides)]
    assert all(p == parsed[0] for p in parsed)
    assert parsed[0]["overrides"] == overrides and parsed[0]["case"] == "hexagon" and parsed[0]["list_runs"]
    plain = config.make_parser("stages 01-03, 05")
    parsed = [vars(plain.parse_args(argv)) for argv in orderings(["--profile", "smoke"], overrides)]
    assert all(p == parsed[0] for p in parsed) and parsed[0]["overrides"] == overrides


# Stages with inputs: on an empty artifacts dir each prints its resolved config (-v), then fails naming the
# missing input. 04 with rl.methods=[sac, spirl]: sac needs nothing, so only a check of every run's
# inputs before the first run keeps it from writing sac's run.
WITH_INPUTS = {2: (["--case", "hexagon"], "01_collect_demos.py"), 3: (["--case", "hexagon"], "01_collect_demos.py"),
               4: (["--case", "hexagon", "--seed", "0"], "02_train_vae_priors.py"),
               5: ([], "04_train_mprrl.py")}


@pytest.mark.parametrize("stage", sorted(WITH_INPUTS))
def test_stage_with_missing_input_writes_nothing_and_parses_overrides_anywhere(stage, tmp_path):
    extra, maker = WITH_INPUTS[stage]
    art = tmp_path / "art"
    overrides = [f"artifacts_dir={art}", "seed=5", "rl.methods=[sac, spirl]", f"results_dir={art / 'results'}"]
    expected = config.dump(config.load("smoke", overrides))  # what the stage must print
    argv = orderings(["--profile", "smoke", "-v"] + extra, overrides)[-1]  # overrides in groups around the options
    proc = run_stage(STAGES[stage], *argv, check=False)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert maker in proc.stderr, proc.stderr[-2000:]
    assert expected in proc.stdout
    assert list(tmp_path.iterdir()) == []  # no folder, no file


@pytest.mark.parametrize("script", [STAGES[1], "bench/bench_sim.py", "bench/peer_sb3.py"])
def test_every_override_group_is_read(script, tmp_path):
    """Scripts that would start work: a bad value in the last group of overrides stops them (exit 2)."""
    if script == "bench/peer_sb3.py":
        pytest.importorskip("stable_baselines3")
    art = tmp_path / "art"
    option = "--steps=3" if script == "bench/bench_sim.py" else "--force"
    proc = run_stage(script, f"artifacts_dir={art}", "--profile", "smoke", "seed=5", option, "demos.per_task=-1",
                     check=False)
    assert proc.returncode == 2 and "demos.per_task: must be in" in proc.stderr, proc.stderr[-2000:]
    assert "unrecognized arguments" not in proc.stderr and not art.exists()


def test_a_stage_names_its_config_file_in_one_line_and_prints_it_whole_with_verbose(tmp_path, capsys):
    parser = config.make_parser("a stage")
    _, cfg = config.from_cli(parser, ["--profile", "smoke", f"artifacts_dir={tmp_path}"])
    assert capsys.readouterr().out == ""
    path = artifacts.save_config(cfg, tmp_path / "demos")
    assert capsys.readouterr().out == f"config: {path}\n" and path.read_text() == config.dump(cfg)
    config.from_cli(parser, ["--profile", "smoke", f"artifacts_dir={tmp_path}", "--verbose"])
    assert config.dump(cfg) in capsys.readouterr().out
    artifacts.save_config(cfg, tmp_path / "skills" / "hexagon", announce=False)  # a copy beside one model
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("stage", ["01_collect_demos.py", "02_train_vae_priors.py", "03_train_discriminator.py",
                                   "03b_check_gates.py", "04_train_mprrl.py", "05_eval_plots.py"])
def test_a_bad_override_is_refused_before_torch_or_a_simulator_loads(stage):
    """The stage checks its config first: with torch, pybullet, mujoco and matplotlib made unimportable, a bad
    override still gets its config error and exit 2 (an import before the check would fail otherwise)."""
    blocked = "torch pybullet mujoco gymnasium_robotics matplotlib".split()
    code = (f"import runpy, sys; sys.modules.update(dict.fromkeys({blocked!r})); "
            f"sys.argv = [{stage!r}, 'demos.nonsense=1']; runpy.run_path({str(ROOT / stage)!r}, run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "config error: " in proc.stderr and "demos.nonsense" in proc.stderr, proc.stderr
