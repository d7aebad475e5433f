"""Every command the README shows is run here, as a newcomer would type it, on tiny settings: a moved script,
a renamed target or a stale snippet fails CI, not a reader.

make commands run as dry runs (`make -n`: the target exists and the config resolves; the targets themselves are
the smoke chain's, tested elsewhere), stage commands run for real on the smoke profile into a scratch folder, and
the Python snippet runs from outside the repository."""
import re
import shlex
import subprocess
import sys

import pytest
from conftest import ROOT
from test_install import require_installed_kit

README = (ROOT / "README.md").read_text()
# Commands that need what CI has not: a running Ray cluster (tests/test_cluster.py covers the launcher).
NEEDS_A_CLUSTER = ("RAY_ADDRESS=", "--address auto")


def blocks(language):
    return re.findall(rf"^```{language}\n(.*?)^```", README, flags=re.S | re.M)


def commands(prefix):
    """The README's command lines that start with `prefix` (code blocks, and `make ...` spans in the text)."""
    lines = [line.split("#")[0].strip() for block in blocks("bash") for line in block.splitlines()]
    if prefix == "make":
        lines += re.findall(r"`(make [^`]+)`", README)
    return sorted({line for line in lines if line.startswith(prefix)})


def test_the_readme_shows_commands():
    assert {"make all", "make test", "make smoke"} <= set(commands("make"))
    assert len(commands(".venv/bin/python")) >= 4


@pytest.mark.parametrize("command", commands("make"))
def test_every_make_command_of_the_readme_resolves(command):
    if any(part in command for part in NEEDS_A_CLUSTER):
        pytest.skip("needs a running Ray cluster")
    if any(c in command for c in "<[$"):  # a placeholder such as DOMAIN=<name> or [RAY_ADDRESS=host:port]
        pytest.skip("a placeholder, not a command")
    out = subprocess.run(["make", "-n", *shlex.split(command)[1:]], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, f"{command}:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"


@pytest.mark.parametrize("command", commands(".venv/bin/python"))
def test_every_stage_command_of_the_readme_runs(command, tmp_path):
    """Each on the smoke profile into tmp_path (it never writes artifacts/ or results/); stage 04's training
    commands list the run they select (--list-runs: the same parsing and config, no models needed)."""
    if any(part in command for part in NEEDS_A_CLUSTER):
        pytest.skip("needs a running Ray cluster")
    words = [w for w in shlex.split(command)[1:] if not w.startswith("artifacts_dir=")]
    if "--profile" not in words:
        words += ["--profile", "smoke"]
    if words[0] == "04_train_mprrl.py" and "--list-runs" not in words:
        words.append("--list-runs")
    words += [f"artifacts_dir={tmp_path}/a", f"results_dir={tmp_path}/r"]
    out = subprocess.run([sys.executable, *words], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"{command}:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"


def test_the_python_snippet_of_the_readme_runs_from_outside_the_repository(tmp_path):
    require_installed_kit()
    (snippet,) = blocks("python")
    out = subprocess.run([sys.executable, "-c", snippet + "\nprint('ran')"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ran"), out.stderr[-3000:]


# ---- the numbers the README shows come from committed tables ----
HEADLINE = [("maze", "T"), ("maze", "C"), ("peg", "hexagon"), ("peg", "square")]  # its v4 table's columns


def test_the_headline_table_is_the_committed_results():
    """Each cell of the README's v4 table is the IQM [95% CI] of final success in results/<domain>/results.csv."""
    import pandas as pd
    tables = {d: pd.read_csv(ROOT / "results" / d / "results.csv").set_index(["case", "method"]) for d in ("maze", "peg")}
    header = "| method | " + " | ".join(f"{d} {c}" for d, c in HEADLINE) + " |"
    assert header in README
    rows = README.split(header, 1)[1].split("\n\n", 1)[0].strip().splitlines()[1:]
    assert len(rows) == len({m for _, m in tables["maze"].index}), "one row per method of the maze grid"
    for row in rows:
        method, *cells = [c.strip() for c in row.strip("|").split("|")]
        for (domain, case), text in zip(HEADLINE, cells, strict=True):
            key = (case, method.strip("`"))
            if key not in tables[domain].index:
                assert text == "not run", (key, text)
                continue
            r = tables[domain].loc[key]
            assert text == f"{r.eval_success_iqm:.2f} [{r.eval_success_iqm_lo:.2f}, {r.eval_success_iqm_hi:.2f}]", key
