"""End to end: the whole chain 01 -> 05 on the smoke profile, as `make smoke` runs it."""
import pandas as pd
import pytest

from infra import config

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
    for case in cfg.cases:
        for name in (f"{case}_curves.png", f"waypoints_{case}.png"):
            path = smoke_results / name
            assert path.read_bytes()[:8] == PNG_MAGIC, name
            assert path.stat().st_size > 5000, f"{name} looks empty"


def test_every_stage_saved_its_config(smoke_chain, smoke_results):
    for folder in ["demos", "skills", "discriminator"]:
        saved = (smoke_chain.dir / folder / "config.yaml").read_text()
        assert "profile: smoke" in saved
    assert "profile: smoke" in (smoke_results / "config.yaml").read_text()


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
    adaptive = {m for m in cfg.rl.methods if config.METHODS[m]["weights"] == "adaptive"}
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
