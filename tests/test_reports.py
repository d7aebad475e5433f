"""The numbers a report writes by hand are those of the committed tables they come from: a remade table whose
report was not updated fails here, not a reader."""
import re

import pandas as pd
import pytest

from conftest import ROOT


def table_rows(text, first_cell):
    """{first cell: [other cells]} of the markdown table whose rows start with `first_cell` prefixes."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0].startswith(first_cell):
            rows[cells[0]] = cells[1:]
    return rows


def numbers(cell):
    return [float(x) for x in re.findall(r"\d+\.\d+", cell)]


def test_the_maze_reports_gates_table_is_gates_csv():
    """results/maze/README.md's gates table: G2, G3, G4 (learned priors), G5 and the demos discriminator, case by
    case, against gates.csv and the discriminators' metrics.csv (accuracy where the mazes are alike)."""
    text = (ROOT / "results/maze/README.md").read_text()
    gates = pd.read_csv(ROOT / "results/maze/gates.csv")
    metrics = pd.read_csv(ROOT / "results/maze/inputs/discriminator/metrics.csv")
    rows = table_rows(text, "G")
    rows |= table_rows(text, "demos D where")
    for i, case in enumerate(("T", "C")):
        g = gates[gates.case == case]
        value = lambda gate, source: float(g[(g.gate == gate) & g.source.str.startswith(source)].value.iloc[0])
        alike = lambda model: float(metrics[(metrics.model == model) & (metrics.metric == "accuracy")
                                            & (metrics.data == "alike")].value.iloc[0])
        own = g[g.gate == "own prior"]
        assert numbers(rows["G2 own prior alone on its own maze"][i]) == [round(v, 2) for v in own.value]
        non_target = g[g.gate == "non-target prior"].value
        assert numbers(rows["G3 each non-target prior alone on the target; pooled"][i]) == \
            [round(v, 2) for v in non_target]
        assert numbers(rows["G4 region switch, learned priors"][i]) == [round(value("region switch (priors)", ""), 2)]
        dyn = g[(g.gate == "discriminator (differ)") & g.source.str.contains("_dynamics")].iloc[0]
        exact = float(re.search(r"exact (\d\.\d+)", dyn.source).group(1))
        assert numbers(rows["G5 dynamics D where s' differs, up to mazes alike (exact)"][i]) == \
            [round(dyn.value, 3), exact]
        assert numbers(rows["G5 dynamics D elsewhere (chance 0.33)"][i]) == [round(alike(f"{case}_dynamics"), 2)]
        demos = g[(g.gate == "discriminator (differ)") & ~g.source.str.contains("_dynamics")].iloc[0]
        exact = float(re.search(r"exact (\d\.\d+)", demos.source).group(1))
        assert numbers(rows["demos D where s' differs, up to mazes alike (exact); elsewhere"][i]) == \
            [round(demos.value, 2), exact, round(alike(case), 2)]


def test_every_gate_code_the_code_and_the_docs_name_is_defined_once():
    """A gate code (G1-G9, P2) named in mprrl/, a stage, params.yaml or docs/method.md is a key of
    mprrl/gates.py's GATES, and docs/method.md's table lists every one of them."""
    from mprrl.gates import GATES
    texts = [p.read_text() for p in [*(ROOT / "mprrl").rglob("*.py"), *ROOT.glob("0*.py"), ROOT / "params.yaml"]]
    named = {code for text in texts for code in re.findall(r"\b(G[1-9]|P2)\b", text)}
    assert named <= set(GATES), sorted(named - set(GATES))
    method = (ROOT / "docs/method.md").read_text()
    assert all(re.search(rf"^\| {code}\b", method, re.M) or f"the peg's {code}" in method for code in GATES)


def test_no_code_cites_a_file_outside_the_repository():
    """The design choices the code follows are in docs/method.md and the reports, not in a SPEC the checkout lacks."""
    sources = [*(ROOT / "mprrl").rglob("*.py"), *ROOT.glob("0*.py"), *(ROOT / "bench").glob("*.py")]
    citing = [f"{p.relative_to(ROOT)}:{i}" for p in sources for i, line in enumerate(p.read_text().splitlines(), 1)
              if re.search(r"\bSPEC\b", line)]
    assert not citing, citing


def headline_table(domain):
    """The v4 headline table a domain's report opens with: each row's final success IQM [95% CI] per case, from
    results/<domain>/results.csv, in the grid's order."""
    table = pd.read_csv(ROOT / "results" / domain / "results.csv")
    cases = list(dict.fromkeys(table.case))
    lines = ["| method | " + " | ".join(f"{c}: final success IQM [95% CI]" for c in cases) + " |",
             "|---|" + "---|" * len(cases)]
    for method in dict.fromkeys(table.method):
        cells = []
        for case in cases:
            r = table[(table.case == case) & (table.method == method)].iloc[0]
            cells.append(f"{r.eval_success_iqm:.2f} [{r.eval_success_iqm_lo:.2f}, {r.eval_success_iqm_hi:.2f}]")
        lines.append(f"| `{method}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("domain", ["peg", "maze"])
def test_each_report_opens_with_its_headline_table(domain):
    """results/<domain>/README.md shows results.csv's headline table before its contents list."""
    text = (ROOT / "results" / domain / "README.md").read_text()
    assert headline_table(domain) in text.split("Contents")[0]
