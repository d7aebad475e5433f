"""End to end on the maze: the chain 01 -> 05 on the smoke profile (as `make smoke DOMAIN=maze`), its gate table,
the maze's own figures, and the leak test: the target maze's demos and probes reach only its oracle."""
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import torch

from conftest import ROOT, identical, poison_demos, run_stage
from mprrl import config
from mprrl import methods

CFG = config.load("smoke", ["domain=maze"])
CASE = "T"  # the case the leak test reruns alone; T is also a prior of case C, so its demos are not unused
PNG_MAGIC, GIF_MAGIC = b"\x89PNG\r\n\x1a\n", b"GIF89a"
GATE_KINDS = {"expert", "own prior", "non-target prior", "discriminator (differ)", "region switch (priors)",
              *(f"scripted: {k}" for k in ("own expert", "single prior", "uniform average", "region switch"))}


@pytest.fixture(scope="module")
def maze(maze_smoke_chain):
    maze_smoke_chain.upto(5)
    return maze_smoke_chain.dir


@pytest.fixture(scope="module")
def results(maze):
    return maze / "results"


def assert_image(path, magic=PNG_MAGIC):
    assert path.read_bytes()[:len(magic)] == magic, path.name
    assert path.stat().st_size > 5000, f"{path.name} looks empty"


# ---- stage 03b: the gates and the family figure ----
def test_gate_table_has_every_kind_for_every_case(results):
    table = pd.read_csv(results / "gates.csv")
    assert list(table.columns) == ["gate", "case", "source", "task", "value", "threshold", "holds"]
    assert set(table["case"]) == set(CFG.cases)
    for case, rows in table.groupby("case"):
        assert set(rows["gate"]) == GATE_KINDS, case
        assert rows["value"].between(0, 1).all(), case
        assert len(rows[rows.gate == "discriminator (differ)"]) == 2  # demo-trained and dynamics
    markdown = (results / "gates.md").read_text()
    for case in CFG.cases:
        assert f"### case `{case}`" in markdown
    assert "](family.png)" in markdown
    assert_image(results / "family.png")
    vae = torch.load(results.parent / "skills" / "T" / "skill_model.pt", weights_only=False)["vae"]
    assert CFG.skills.decoder == "open_loop" and "obs_dim" not in vae["kwargs"]  # the maze decodes open loop
    card = pd.read_csv(results / "family_card.csv")  # the maze's card: its two cases (no card_cases)
    assert set(card["target"]) == set(CFG.cases) and len(card) == sum(len(p) + 3 for p in CFG.cases.values())
    assert "## The family card" in markdown


def test_scripted_region_switch_solves_what_single_experts_do_not(results):
    """SPEC section 10's scripted checks, also on the smoke profile's few episodes: they need no learning."""
    table = pd.read_csv(results / "gates.csv")
    scripted = table[table.gate.str.startswith("scripted: ")]
    assert (scripted[scripted.gate == "scripted: region switch"]["value"] == 1).all()
    assert (scripted[scripted.gate == "scripted: single prior"]["value"] == 0).all()


# ---- stage 05: tables and the maze's figures ----
def test_results_table_has_one_row_per_case_and_method(results):
    table = pd.read_csv(results / "results.csv")
    expected = {(case, method) for case in CFG.cases for method in CFG.rl.methods}
    assert set(zip(table["case"], table["method"])) == expected and len(table) == len(expected)


def test_maze_figures_and_rollouts(results):
    markdown = (results / "results.md").read_text()
    for case in CFG.cases:
        for name in (f"trajectories_{case}.png", f"weights_{case}.png"):
            assert_image(results / name)
            assert f"]({name})" in markdown, name
        assert_image(results / f"rollout_{case}.gif", GIF_MAGIC)


def test_trajectories_are_stage_04s_last_evaluation(maze, results):
    """On the smoke profile the last evaluation is one episode from the first evaluation reset seed, with the
    policy the final checkpoint holds: the figure's rebuilt policy must end as it did."""
    assert CFG.rl.eval_episodes == 1 and CFG.rl.seeds == 1
    table = pd.read_csv(results / "trajectories.csv")
    assert set(zip(table["case"], table["method"])) == {(c, m) for c in CFG.cases for m in CFG.rl.methods}
    for (case, method), rows in table.groupby(["case", "method"]):
        last = pd.read_csv(maze / "rl" / case / method / "seed0" / "eval.csv").iloc[-1]
        assert float(rows["success"].iloc[0]) == last["eval_success_rate"], (case, method)
        assert rows["step"].tolist() == list(range(len(rows))), (case, method)
        assert len(rows) - 1 <= CFG.env.episode_steps
        x0 = rows["x"].iloc[0] + CFG.env.grid_shape[1] / 2  # PointMaze's x of the start, from the west wall
        assert CFG.env.start_column <= x0 < CFG.env.start_column + 1, (case, method)  # a task start


def test_weights_along_the_trajectory_follow_stage_04s_rule(results):
    """Uniform for the first skill, constant within a skill, summing to 1, along mprrl_adaptive's own path."""
    table, paths = pd.read_csv(results / "weights_along_trajectory.csv"), pd.read_csv(results / "trajectories.csv")
    assert set(table["case"]) == set(CFG.cases) and set(table["method"]) == {"mprrl_adaptive"}
    for case, rows in table.groupby("case"):
        w = rows[[f"w_{p}" for p in CFG.cases[case]]].to_numpy()
        assert np.allclose(w.sum(1), 1, atol=1e-5)
        assert np.allclose(w[rows["skill"].to_numpy() == 0], 1 / w.shape[1])
        assert (rows.groupby("skill")[[f"w_{p}" for p in CFG.cases[case]]].nunique() == 1).all().all()
        assert rows["skill"].max() >= 1 and not np.allclose(w, 1 / w.shape[1]), "the weights never moved"
        path = paths[(paths.case == case) & (paths.method == "mprrl_adaptive")]
        assert np.allclose(rows[["x", "y"]].to_numpy(), path[["x", "y"]].to_numpy(), atol=1e-6)


# ---- the leak test ----
def test_target_demos_reach_only_its_oracle(maze, tmp_path):
    """Poison the target maze's demos and probes: the case's skill model and BC policy are bit-identical and
    their fingerprints (which hash every input file) unchanged, its oracle changes. With the target's demo and
    probe files deleted, stage 03 still trains both of the case's discriminators, bit-identical; stage 02 then
    stops, naming the file only the oracle reads."""
    folder = tmp_path
    shutil.copytree(maze / "demos", folder / "demos")
    poison_demos(folder, [CASE, f"probe_{CASE}"])
    args = ["--profile", "smoke", "domain=maze", f"artifacts_dir={folder}", "--case", CASE]
    run_stage("02_train_vae_priors.py", *args)
    for rel in [f"skills/{CASE}/skill_model.pt", f"skills/{CASE}/bc_policy.pt"]:
        assert identical(maze / rel, folder / rel), f"{rel} changed when the target's demos changed"
    same_stamp = lambda model: ((maze / "skills" / model / "fingerprint.txt").read_text()
                                == (folder / "skills" / model / "fingerprint.txt").read_text())
    assert same_stamp(CASE) and not same_stamp(f"oracle_{CASE}")
    rel = f"skills/oracle_{CASE}/skill_model.pt"
    assert not identical(maze / rel, folder / rel), "the oracle should be trained on the target's demos"
    scored = pd.read_csv(folder / "skills" / CASE / "metrics.csv", keep_default_na=False)
    assert CASE not in set(scored["data"]) | set(scored["prior"])  # the target is never scored by its case

    (folder / "demos" / f"{CASE}.npz").unlink()
    (folder / "demos" / f"probe_{CASE}.npz").unlink()
    run_stage("03_train_discriminator.py", *args)
    for rel in [f"discriminator/{CASE}/discriminator.pt", f"discriminator/{CASE}_dynamics/discriminator.pt"]:
        assert identical(maze / rel, folder / rel), rel
    proc = run_stage("02_train_vae_priors.py", *args, check=False)
    assert proc.returncode != 0 and f"{CASE}.npz" in proc.stderr + proc.stdout  # only the oracle needs it


# ---- the development tool: learner health and gate G7 (mprrl/domains/maze/health.py) ----
def test_health_scores_the_oracle_at_one_and_every_rule_between_zero_and_one(maze, tmp_path):
    """On the smoke chain's _wps runs: the privileged oracle agrees with itself on every replay and evaluation state
    (exactly 1), each rule's agreement is a weight in [0, 1], the G7 table admits by gates.weight_agreement_min, and
    the figures are drawn."""
    out = tmp_path / "health.csv"
    subprocess.run([sys.executable, "-m", "mprrl.domains.maze.health", "--profile", "smoke", f"artifacts_dir={maze}",
                    "--out", str(out), "--figures", str(tmp_path)], cwd=ROOT, check=True, timeout=900)
    table, gate = pd.read_csv(out), pd.read_csv(tmp_path / "g7.csv")
    wps = {m for m in CFG.rl.methods if methods.METHODS[m].start == "weighted_prior"}
    assert set(table["method"]) == wps and set(table["case"]) == set(CFG.cases)
    oracle = table[table.method == "mprrl_oracle_w_wps"]
    np.testing.assert_allclose(oracle[["agreement_replay", "agreement_eval"]], 1.0, atol=1e-6)
    assert table[["agreement_replay", "agreement_eval", "success", "success_pi_star"]].stack().between(0, 1).all()
    scores = gate.drop(columns=["method", "seeds", "admitted"])
    assert (gate["admitted"] == (scores >= CFG.gates.weight_agreement_min).all(axis=1)).all()
    for case in CFG.cases:
        assert_image(tmp_path / f"weights_along_{case}.png")
        assert_image(tmp_path / f"weight_map_{case}.png")


# ---- the development tool: which evidence gives the right weights (mprrl/domains/maze/evidence_check.py) ----
def test_evidence_check_regenerates_the_runs_episodes_and_scores_each_target(maze, tmp_path):
    """On the smoke chain's evidence-to-go runs: every skill of the replay buffer is replayed to the state it was
    stored with (else the tool stops), and each source x target's agreement with the oracle is a weight in [0, 1]."""
    out = tmp_path / "evidence.csv"
    subprocess.run([sys.executable, "-m", "mprrl.domains.maze.evidence_check", "--profile", "smoke", f"artifacts_dir={maze}",
                    "--out", str(out)], cwd=ROOT, check=True, timeout=900)
    table = pd.read_csv(out)
    assert set(table.method) == {"mprrl_evidence_w", "mprrl_evidence_w_wps"} and set(table.case) == set(CFG.cases)
    assert set(zip(table.source, table.target)) == {(s, t) for s in ("D", "exact") for t in ("to_go", "first_visit")}
    assert table.agreement.between(0, 1).all() and (table.states > 0).all()


def test_exact_evidence_is_zero_where_the_mazes_agree_and_first_visit_sums_one_place():
    from mprrl.domains.maze import evidence_check as ec
    consistent = np.array([[True, True, True], [True, False, False], [False, True, True], [False, False, False]])
    llr = ec.exact_llr(consistent, 0.05)
    np.testing.assert_allclose(llr[0], 0.0, atol=1e-12)  # alike in every maze: no evidence
    np.testing.assert_allclose(llr[3], 0.0, atol=1e-12)  # none gives the observed s': uniform, none either
    hand = lambda p: np.log(0.95 * p + 0.05 / 3) + np.log(3)
    np.testing.assert_allclose(llr[1], [hand(1), hand(0), hand(0)])
    np.testing.assert_allclose(llr[2], [hand(0), hand(0.5), hand(0.5)])
    # differing transitions at t = 2, 3 (cell (2, 3)) and 5 (cell (2, 6)): ahead of t <= 2 the first visit is 2-3
    evidence = np.arange(6 * 3, dtype=float).reshape(6, 3)
    differ = np.array([False, False, True, True, False, True])
    cells = np.array([[3, 1], [3, 2], [2, 3], [2, 3], [2, 4], [2, 6]])
    out = ec.first_visit(evidence, differ, cells)
    for t in (0, 1, 2):
        np.testing.assert_allclose(out[t], evidence[2] + evidence[3])
    np.testing.assert_allclose(out[3], evidence[3])
    np.testing.assert_allclose(out[4], evidence[5])
    np.testing.assert_allclose(out[5], evidence[5])
