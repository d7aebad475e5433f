"""End to end: the whole chain 01 -> 05 on the smoke profile, as `make smoke` runs it."""
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from mprrl.infra import artifacts
from mprrl import methods
from mprrl import config

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def smoke_results(smoke_chain):
    smoke_chain.upto(5)
    return smoke_chain.dir / "results"


def test_results_table_has_one_row_per_case_and_method(smoke_results):
    cfg = config.load("smoke")
    table = pd.read_csv(smoke_results / "results.csv")
    expected = {(case, method) for case in cfg.cases for method in cfg.rl.methods}
    assert set(zip(table["case"], table["method"])) == expected
    assert len(table) == len(expected)
    for col in [c for c in table.columns if "success" in c and table[c].dtype.kind == "f"]:
        assert table[col].dropna().between(0, 1).all(), col
    assert (smoke_results / "results.md").read_text().count("|") > 10


def test_family_card_has_every_target_and_source(smoke_results):
    cfg = config.load("smoke")
    card = pd.read_csv(smoke_results / "family_card.csv")
    targets = config.model_cases(cfg)
    assert set(card["target"]) == set(targets) and card["success"].between(0, 1).all()
    for target, priors in targets.items():
        assert list(card[card.target == target]["source"]) == [*priors, "pooled", "product", "own"]
    assert "## The family card" in (smoke_results / "gates.md").read_text()
    assert (smoke_results / "family_card.png").read_bytes()[:8] == PNG_MAGIC


def test_figures_are_pngs(smoke_results):
    cfg = config.load("smoke")
    assert (smoke_results / "summary_intervals.png").read_bytes()[:8] == PNG_MAGIC
    for case in cfg.cases:
        for name in (f"{case}_curves.png", f"waypoints_{case}.png"):
            path = smoke_results / name
            assert path.read_bytes()[:8] == PNG_MAGIC, name
            assert path.stat().st_size > 5000, f"{name} looks empty"


def test_every_stage_saved_its_config(smoke_chain, smoke_results):
    """Beside a model, only the settings that made it (a change to rl.methods leaves the models' configs, and so
    the input store, as they are); beside the results, all of it."""
    import yaml
    made_from = {"demos": {"env", "demos"}, "skills": {"skills", "env", "cases", "card_cases"},
                 "discriminator": {"discriminator", "skills", "cases"}}
    for folder, sections in made_from.items():
        for path in [smoke_chain.dir / folder / "config.yaml", *(smoke_chain.dir / folder).glob("*/config.yaml")]:
            saved = yaml.safe_load(path.read_text())
            assert saved["profile"] == "smoke" and set(saved) == {"profile", "domain", "seed", *sections}, path
    assert "rl" in yaml.safe_load((smoke_results / "config.yaml").read_text())


def test_discriminator_on_target_demos(smoke_results):
    cfg = config.load("smoke")
    table = pd.read_csv(smoke_results / "discriminator_on_target.csv")
    assert set(table["case"]) == set(cfg.cases) and set(table["group"]) == {"demos", "dynamics"}
    for (case, _), rows in table.groupby(["case", "group"]):
        priors, rows = cfg.cases[case], rows.set_index("transitions")
        assert "all" in rows.index and (rows["n"] > 0).all()
        for kind in ("softmax", "argmax"):  # probabilities and shares over the case's priors
            total = rows[[f"{kind}_{p}" for p in priors]].sum(axis=1)
            assert total.between(1 - 1e-5, 1 + 1e-5).all(), (case, kind)
        parts = [t for t in rows.index if t != "all"]  # the two sides of the domain's split (domain.split)
        assert sum(rows.loc[t, "n"] for t in parts) == rows.loc["all", "n"]


def test_adaptive_weights_by_misalignment(smoke_chain, smoke_results):
    cfg = config.load("smoke")
    table = pd.read_csv(smoke_results / "weights_by_misalignment.csv")
    assert set(table["case"]) == set(cfg.cases)
    adaptive = {m for m in cfg.rl.methods if methods.METHODS[m].weights == "adaptive"}
    assert set(table["group"]) == adaptive  # one table per adaptive-weight method
    for (case, _), rows in table.groupby(["case", "group"]):
        priors = cfg.cases[case]
        used = rows[rows["n"] > 0]
        assert len(used), case  # the smoke run's buffer has skills after an episode's first
        total = used[[f"w_{p}" for p in priors]].sum(axis=1)
        assert total.between(1 - 1e-5, 1 + 1e-5).all(), case
        # no more skills than the run stored: episodes x (steps / H) per seed
        assert rows["n"].sum() <= cfg.rl.seeds * cfg.rl.episodes * cfg.env.episode_steps // cfg.skills.horizon


def test_prior_rollouts(smoke_results):
    """Each prior shape's prior, the pooled and the oracle prior, rolled out on the target."""
    cfg = config.load("smoke")
    table = pd.read_csv(smoke_results / "prior_rollouts.csv")
    for case, priors in cfg.cases.items():
        rows = table[table["case"] == case]
        assert list(rows["prior"]) == [*priors, "pooled", f"{case} (oracle)"]
        assert (rows["episodes"] == cfg.plots.prior_rollout_episodes).all()
        assert rows["success_rate"].between(0, 1).all() and (rows["mean_return"] < cfg.env.success_bonus).all()


# ---- the development tool behind a peg oracle (mprrl/domains/peg/yaw_oracle.py) ----
def test_yaw_oracle_bins_each_prior_alone_and_reads_the_runs_weights_by_yaw(smoke_chain, smoke_results, tmp_path):
    """Each source alone per 15-degree bin of the initial raw yaw: every episode in one bin, the bin's best the
    argmax of the non-target priors ("" where none succeeds); then the runs' weights by bin: uniform weights are
    1/m in every bin with states, so their agreement with any bin's best is exactly 1/m."""
    cfg = config.load("smoke")
    args = ["--profile", "smoke", f"artifacts_dir={smoke_chain.dir}", "--out", str(tmp_path)]
    subprocess.run([sys.executable, "-m", "mprrl.domains.peg.yaw_oracle", "--episodes", "4", *args], cwd=ROOT, check=True,
                   timeout=900)
    table = pd.read_csv(tmp_path / "yaw_oracle.csv")
    for case, priors in cfg.cases.items():
        rows = table[table.case == case]
        assert set(rows.source) == {*priors, "own"} and len(rows) == 12 * (len(priors) + 1)
        assert (rows.groupby("source").episodes.sum() == 4).all()
        for lo, b in rows.groupby("yaw_lo_deg"):
            others = b[b.source != "own"].dropna(subset=["success"])
            expected = others.source[others.success.idxmax()] if len(others) and others.success.max() > 0 else ""
            assert (b.best.fillna("") == expected).all(), (case, lo)
        # stage 03b's table, the oracle's (gates.yaw_oracle_episodes = 4 on smoke): the same episodes, no own prior
        stage = artifacts.read_csv(smoke_chain.dir / "gates" / case / "yaw_oracle.csv")
        as_read = lambda t: t.astype({"best": object})  # a case where no bin has a best reads back as floats (NaN)
        pd.testing.assert_frame_equal(as_read(stage), as_read(rows[rows.source != "own"].reset_index(drop=True)))
    subprocess.run([sys.executable, "-m", "mprrl.domains.peg.yaw_oracle", "--weights", *args], cwd=ROOT, check=True,
                   timeout=900)
    found = pd.read_csv(tmp_path / "weights_vs_yaw.csv")
    for case, priors in cfg.cases.items():
        uniform = found[(found.case == case) & (found.method == "mprrl_uniform") & (found.states > 0)]
        assert len(uniform) and np.allclose(uniform[[f"w_{p}" for p in priors]], 1 / 3, atol=1e-6)
        assert np.allclose(uniform.agreement.dropna(), 1 / 3, atol=1e-6)
    gate = pd.read_csv(tmp_path / "g7.csv").set_index(["case", "method"])  # G7: uniform has no majority anywhere
    for case in cfg.cases:
        if (case, "mprrl_uniform") in gate.index:
            assert gate.loc[(case, "mprrl_uniform"), "agreement"] == pytest.approx(1 / 3, abs=1e-3)
            assert not gate.loc[(case, "mprrl_uniform"), "admitted"]
    for case in set(found.case):
        assert (tmp_path / f"weights_vs_yaw_{case}.png").read_bytes()[:8] == PNG_MAGIC
