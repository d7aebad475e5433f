"""Stage 05 on a synthetic artifacts dir: figures, tables, missing runs, and the plotted numbers
recomputed independently from the progress CSVs; the uncertainty columns (IQM, P(improvement)) against
scipy's trim_mean; the peg's own figures (mprrl/domains/peg/figures.py) on a tiny skill model."""
import itertools
import json

import matplotlib.colors
import matplotlib.image
import numpy as np
import pandas as pd
import pytest
from scipy.stats import trim_mean

from mprrl.infra import artifacts
from mprrl import methods as registry

from mprrl import config
from conftest import run_stage

import mprrl.report.curves, mprrl.report.markdown, mprrl.report.runs, mprrl.report.style, mprrl.report.tables
from mprrl import report

EPISODES, SMOOTH, FINAL, REPS = 40, 5, 8, 200  # REPS: bootstrap resamples, few so the tests stay quick
CFG = config.load()
METHODS = list(CFG.rl.methods)
N_SEEDS = CFG.rl.seeds
CASES = dict(CFG.cases)
MISSING_SEED = ("hexagon", "mprrl_hardmax", N_SEEDS - 1)  # no folder at all
INCOMPLETE_SEED = ("square", "sac", 0)                     # folder, progress.csv, but no summary.json
MISSING_METHOD = ("square", "bc_sac")                      # no seed at all


def success_of(method, rng):
    """spirl_oracle: 0 for 10 episodes then always 1 (a known crossing); sac: never; others random."""
    if method == "spirl_oracle":
        return (np.arange(EPISODES) >= 10).astype(float)
    if method == "sac":
        return np.zeros(EPISODES)
    return (rng.random(EPISODES) < np.linspace(0.0, 0.7, EPISODES)).astype(float)


def write_run(run_dir, case, method, seed, complete=True):
    rng = np.random.default_rng([list(CASES).index(case), METHODS.index(method), seed])
    run_dir.mkdir(parents=True)
    success = success_of(method, rng)
    progress = pd.DataFrame({"episode": np.arange(EPISODES), "env_steps": 150 * np.arange(1, EPISODES + 1),
                             "return": rng.normal(-50, 10, EPISODES) + 40 * success,
                             "success": success.astype(bool), "insertion_depth": 0.025 * success})
    weights = rng.dirichlet(np.ones(len(CASES[case])), EPISODES)  # varying, so a mean is checked
    for i, shape in enumerate(CASES[case]):
        progress[f"w_{shape}"] = weights[:, i] if registry.METHODS[method].priors == "per_task" else np.nan
    progress["alpha"] = rng.uniform(0.05, 10.0, EPISODES)
    skill = registry.METHODS[method].learner == "skill"
    progress["kl"] = rng.uniform(0.0, 20.0, EPISODES) if skill else np.nan
    for key in ("critic_loss", "q", "actor_loss") + (("divergence", "floor") if skill else ("entropy",)):
        progress[key] = rng.uniform(0.0, 9.0, EPISODES)
    progress.loc[:2, "critic_loss"] = np.nan  # warm-up: no updates yet
    artifacts.save_csv(run_dir / "progress.csv", progress, checked=True)  # with its digest, as stage 04 writes it
    ev = np.arange(9, EPISODES, 10)
    artifacts.save_csv(run_dir / "eval.csv", pd.DataFrame({"episode": ev, "env_steps": 150 * (ev + 1),
                                                           "eval_success_rate": success[ev], "eval_return": -20.0}),
                       checked=True)
    if complete:
        (run_dir / "summary.json").write_text(json.dumps({"episodes": EPISODES}))


@pytest.fixture(scope="module")
def stage05(tmp_path_factory):
    root = tmp_path_factory.mktemp("stage05")
    for case in CASES:
        for method in METHODS:
            for seed in range(N_SEEDS):
                if (case, method, seed) == MISSING_SEED or (case, method) == MISSING_METHOD:
                    continue
                write_run(root / "rl" / case / method / f"seed{seed}", case, method, seed,
                          complete=(case, method, seed) != INCOMPLETE_SEED)
    proc = run_stage("05_eval_plots.py", f"artifacts_dir={root}", f"results_dir={root / 'results'}",
                     f"plots.smooth_episodes={SMOOTH}", f"plots.final_episodes={FINAL}",
                     f"plots.bootstrap_reps={REPS}")
    return root, root / "results", proc


def test_figures_are_valid_pngs(stage05):
    _, results, proc = stage05
    for case in CASES:
        path = results / f"{case}_curves.png"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = matplotlib.image.imread(path)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 400
        assert image.std() > 0.01  # not a blank canvas
        # no skill model in this fake dir: the waypoint figure is skipped with a warning, not a crash
        assert not (results / f"waypoints_{case}.png").exists()
        assert f"waypoints_{case}.png skipped" in proc.stderr
        assert f"discriminator on the {case} demos skipped" in proc.stderr
        assert f"adaptive weights by yaw misalignment ({case}) skipped" in proc.stderr
        assert f"prior rollouts on {case} skipped" in proc.stderr
    assert (results / "config.yaml").exists()


def test_results_table(stage05):
    _, results, _ = stage05
    table = pd.read_csv(results / "results.csv")
    for col in ["case", "method", "n_seeds", "eval_success_mean", "eval_success_std", "eval_episodes_to_threshold",
                "eval_auc_mean", "eval_auc_std", "final_success_mean", "final_success_std",
                "train_episodes_to_threshold"] + [f"{score}_iqm{end}" for score in ("eval_success", "eval_auc")
                                                  for end in ("", "_lo", "_hi")]:
        assert col in table.columns
    assert sorted(zip(table.case, table.method)) == sorted((c, m) for c in CASES for m in METHODS)
    for col in ["final_success_mean", "eval_success_mean", "eval_auc_mean"]:
        values = table[col].dropna()
        assert len(values) and values.between(0, 1).all()
    steps = table.train_episodes_to_threshold.dropna()
    assert steps.between(SMOOTH, EPISODES).all()
    row = table.set_index(["case", "method"])
    # spirl_oracle: success from episode index 10 on; 4 of the last 5 first at index 13 -> 14 episodes;
    # evaluated after episodes 10, 20, 30, 40 (indices 9, 19, ...): 0, 1, 1, 1 -> 80% first at 20
    oracle = row.loc["hexagon", "spirl_oracle"]
    assert oracle.train_episodes_to_threshold == 14 and oracle.eval_episodes_to_threshold == 20
    assert oracle.final_success_mean == 1.0 and oracle.final_success_std == 0.0
    assert oracle.eval_success_mean == 1.0 and oracle.eval_auc_mean == pytest.approx(0.75)
    sac = row.loc["hexagon", "sac"]
    assert np.isnan(sac.train_episodes_to_threshold) and np.isnan(sac.eval_episodes_to_threshold)
    assert sac.eval_auc_mean == 0
    markdown = (results / "results.md").read_text()
    assert "not reached" in markdown and markdown.count("| spirl_oracle |") == 2 * len(CASES)  # results + diagnostics
    references = [m for m in CFG.plots.improvement_references if m in METHODS]  # a table each, per case
    assert "ordering is undecided" in markdown and markdown.count("| vs spirl_oracle |") == len(CASES) * len(references)


def test_iqm_columns_recomputed_from_eval_csvs(stage05):
    """IQM = scipy.stats.trim_mean(per-seed scores, 0.25); its 95% CI brackets it (3 seeds: both defined)."""
    root, results, _ = stage05
    table = pd.read_csv(results / "results.csv").set_index(["case", "method"])
    for case, method in [("hexagon", "mprrl_adaptive"), ("square", "spirl"), ("hexagon", MISSING_SEED[1])]:
        summaries = sorted((root / "rl" / case / method).glob("seed*/summary.json"))
        evals = [pd.read_csv(s.parent / "eval.csv") for s in summaries]
        row = table.loc[case, method]
        for score, per_seed in (("eval_success", [e.eval_success_rate.iloc[-1] for e in evals]),
                                ("eval_auc", [e.eval_success_rate.mean() for e in evals])):
            assert row[f"{score}_iqm"] == pytest.approx(trim_mean(per_seed, 0.25))
            assert row[f"{score}_iqm_lo"] <= row[f"{score}_iqm"] <= row[f"{score}_iqm_hi"]
    assert table.loc[MISSING_METHOD, ["eval_success_iqm", "eval_auc_iqm_lo"]].isna().all()


def test_improvement_table(stage05):
    """P(reference > other) for every reference with runs (plots.improvement_references) and every other method
    with runs, per case and score, its CI around it."""
    _, results, _ = stage05
    improvement = pd.read_csv(results / "improvement.csv")
    references = [m for m in config.load().plots.improvement_references if m in METHODS]
    assert "mprrl_adaptive" in references and set(improvement.reference) == set(references)
    assert set(improvement.score) == {"eval_success", "eval_auc"}
    for case, reference, score in itertools.product(CASES, references, ("eval_success", "eval_auc")):
        if (case, reference) == MISSING_METHOD:
            continue
        others = {m for m in METHODS if m != reference and (case, m) != MISSING_METHOD}
        rows = improvement[(improvement.case == case) & (improvement.reference == reference)]
        assert set(rows[rows.score == score].other) == others
    improvement = improvement[improvement.reference == "mprrl_adaptive"]
    assert improvement.p.between(0, 1).all() and (improvement.p_lo <= improvement.p).all()
    assert (improvement.p <= improvement.p_hi).all()
    sac = improvement.set_index(["case", "score", "other"]).loc["hexagon", "eval_auc", "sac"]
    assert sac.p >= 0.5  # sac never succeeds here: the reference cannot do worse
    names = {"mprrl_adaptive", *METHODS}
    assert set(improvement.decided) <= {"undecided", *names, *(f"hint: {m}" for m in names)}


def fake_runs(per_seed_evals):
    """{method: [Run]} in memory from {method: [eval success rates at the eval points, one list a seed]}."""
    runs = {}
    for method, seeds in per_seed_evals.items():
        runs[method] = []
        for seed, rates in enumerate(seeds):
            episodes = 10 * np.arange(1, len(rates) + 1) - 1
            progress = pd.DataFrame({"episode": np.arange(episodes[-1] + 1), "return": -1.0, "success": False})
            evals = pd.DataFrame({"episode": episodes, "eval_success_rate": rates, "eval_return": -1.0})
            runs[method].append(report.runs.Run(seed, None, progress, evals))
    return runs


def test_iqm_and_improvement_on_eight_fake_seeds():
    """8 seeds, skewed: the IQM (the middle 4) differs from the mean; P(a method > itself) is 0.5."""
    case = "hexagon"
    finals = [0.0, 0.05, 0.1, 0.5, 0.55, 0.6, 0.9, 1.0]
    adaptive = [[0.0, f] for f in finals]
    by_method = fake_runs({"mprrl_adaptive": adaptive, "mprrl_hardmax": adaptive,  # a copy: itself
                           "sac": [[0.0, 0.0]] * len(finals)})
    cfg = config.load(overrides={"rl.seeds": len(finals), "rl.methods": list(by_method),
                                 "cases": {case: CASES[case]}, "plots.bootstrap_reps": REPS,
                                 "plots.improvement_references": ["mprrl_adaptive"]})
    runs = {(case, m): r for m, r in by_method.items()}
    curves = {"training": report.curves.training_curves(cfg, runs),
              "evaluation": report.curves.evaluation_curves(runs)}
    results = report.tables.results_table(cfg, runs, curves)
    row = results.set_index("method").loc["mprrl_adaptive"]
    assert row.eval_success_iqm == pytest.approx(trim_mean(finals, 0.25)) == pytest.approx(np.mean(finals[2:6]))
    assert row.eval_success_iqm != pytest.approx(np.mean(finals))  # trimming mattered
    assert row.eval_auc_iqm == pytest.approx(trim_mean([f / 2 for f in finals], 0.25))
    for score in ("eval_success", "eval_auc"):
        assert row[f"{score}_iqm_lo"] < row[f"{score}_iqm"] < row[f"{score}_iqm_hi"]
    improvement = report.tables.improvement_table(cfg, runs, results).set_index(["score", "other"])
    for score in ("eval_success", "eval_auc"):
        itself = improvement.loc[score, "mprrl_hardmax"]
        assert itself.p == 0.5 and itself.p_lo <= 0.5 <= itself.p_hi and itself.decided == "undecided"
        assert improvement.loc[score, "sac"].p == pytest.approx(1 - 0.5 / len(finals))  # one tie at 0 of 8


def test_touching_iqm_cis_make_a_hint_not_better():
    """The peg's square case (v3): per-seed final eval successes that give results/peg's numbers (adaptive
    0.55 [0.45, 0.65], uniform 0.42 [0.40, 0.45], spirl 0.77 [0.65, 0.85], oracle 0.98 [0.95, 1.00]).
    P(adaptive > uniform) = 0.94 with a CI above 0.5, but the IQM CIs touch: a hint, not "better"."""
    case, finals = "square", {"mprrl_adaptive": [0.45, 0.55, 0.65], "mprrl_uniform": [0.40, 0.40, 0.45],
                              "spirl": [0.65, 0.80, 0.85], "spirl_oracle": [0.95, 1.0, 1.0]}
    by_method = fake_runs({m: [[0.45, f] for f in seeds] for m, seeds in finals.items()})
    cfg = config.load(overrides={"rl.methods": list(by_method), "cases": {case: CASES[case]},
                                 "plots.bootstrap_reps": 2000, "plots.improvement_references": ["mprrl_adaptive", "spirl"]})
    runs = {(case, m): r for m, r in by_method.items()}
    curves = {"training": report.curves.training_curves(cfg, runs),
              "evaluation": report.curves.evaluation_curves(runs)}
    results = report.tables.results_table(cfg, runs, curves)
    ci = results.set_index("method")[["eval_success_iqm_lo", "eval_success_iqm_hi"]]
    assert ci.loc["mprrl_adaptive"].tolist() == pytest.approx([0.45, 0.65])
    assert ci.loc["mprrl_uniform"].tolist() == pytest.approx([0.40, 0.45])
    improvement = report.tables.improvement_table(cfg, runs, results)
    spirl = improvement[(improvement.reference == "spirl") & (improvement.score == "eval_success")]
    assert spirl.set_index("other").decided.to_dict() == {"mprrl_adaptive": "hint: spirl",  # the same pair, seen from spirl
                                                          "mprrl_uniform": "spirl", "spirl_oracle": "spirl_oracle"}
    improvement = improvement[improvement.reference == "mprrl_adaptive"]
    final = improvement[improvement.score == "eval_success"].set_index("other")
    uniform = final.loc["mprrl_uniform"]
    assert uniform.p == pytest.approx(17 / 18) and uniform.p_lo > 0.5
    assert final.decided.to_dict() == {"mprrl_uniform": "hint: mprrl_adaptive", "spirl": "hint: spirl",
                                       "spirl_oracle": "spirl_oracle"}
    section = "\n".join(report.markdown.improvement_section(cfg, improvement, case))
    assert "| vs mprrl_uniform | 0.94 [0.78, 1.00] | hint: mprrl_adaptive |" in section
    assert "spirl_oracle better" in section and "mprrl_adaptive better" not in section


def test_every_method_gets_its_own_style():
    """Each method of the kit, the peer and any unknown mprrl_* row: a colour of its own (never black), and a
    product-prior (`_pp`) row a dash-dot line with a hollow marker of its weighting's shape."""
    unknown = ["mprrl_adaptive_new", "mprrl_hardmax_new_pp", "mprrl_other"]
    methods = list(METHODS) + [report.runs.PEER] + unknown
    styles = report.style.style_of(methods)
    colours = [matplotlib.colors.to_hex(styles[m]["color"]) for m in methods]
    assert len(set(colours)) == len(methods) and "#000000" not in colours
    for method in methods:
        if method.endswith("_pp"):
            assert styles[method]["linestyle"] == "-." and styles[method]["markerfacecolor"] == "white"
    assert styles["mprrl_hardmax_new_pp"]["marker"] == styles["mprrl_hardmax"]["marker"] == "s"
    assert styles["mprrl_adaptive_new"]["linestyle"] == "-" and styles["mprrl_other"]["marker"] == "h"


def captured_figures(monkeypatch, module):
    """The figures a module saves through artifacts.save_figure, kept (not written) for the test to read."""
    figures = []
    monkeypatch.setattr(module.artifacts, "save_figure", lambda path, fig, dpi=120: figures.append((path, fig)))
    return figures


def test_curves_legend_and_zoom_when_most_methods_sit_at_0(monkeypatch, tmp_path):
    """The legend carries each method's last eval success and the threshold line; with most methods near 0,
    a zoomed panel draws the non-zero ones and names those at 0 at every evaluation."""
    case = "hexagon"
    by_method = fake_runs({"mprrl_adaptive": [[0.0, 0.0]] * 3, "sac": [[0.0, 0.0]] * 3,
                           "mprrl_hardmax": [[0.0, 0.05], [0.0, 0.0], [0.0, 0.1]], "spirl_oracle": [[1.0, 1.0]] * 3})
    cfg = config.load(overrides={"rl.methods": list(by_method), "cases": {case: CASES[case]}})
    runs = {(case, m): r for m, r in by_method.items()}
    curves = {"training": report.curves.training_curves(cfg, runs),
              "evaluation": report.curves.evaluation_curves(runs)}
    figures = captured_figures(monkeypatch, report.curves)
    report.curves.plot_curves(cfg, case, runs, curves, tmp_path)
    (path, fig), = figures
    assert path.name == f"{case}_curves.png" and len(fig.axes) == 4  # eval, zoom, training success, return
    legend = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
    assert legend == ["mprrl_adaptive: 0.00 ± 0.00", "sac: 0.00 ± 0.00", "mprrl_hardmax: 0.05 ± 0.04",
                      "spirl_oracle: 1.00 ± 0.00", f"success threshold {cfg.plots.success_threshold:g}"]
    zoom = fig.axes[1]
    assert [line.get_color() for line in zoom.get_lines()] == [report.style.STYLE["mprrl_hardmax"]["color"]]
    assert "mprrl_adaptive, sac" in " ".join(t.get_text() for t in zoom.texts)
    for kept, panels, box in ((["mprrl_hardmax", "spirl_oracle"], 3, None),  # one of two near 0: not most
                              (["mprrl_adaptive", "sac", "spirl_oracle"], 3, 0)):  # nothing to zoom: box on eval
        cfg = config.load(overrides={"rl.methods": kept, "cases": {case: CASES[case]}})
        report.curves.plot_curves(cfg, case, {(case, m): runs[case, m] for m in kept}, curves, tmp_path)
        fig = figures[-1][1]
        boxed = [i for i, ax in enumerate(fig.axes) if ax.texts]
        assert len(fig.axes) == panels and boxed == ([] if box is None else [box])


def test_missing_runs_are_reported(stage05):
    _, results, proc = stage05
    row = pd.read_csv(results / "results.csv").set_index(["case", "method"])
    case, method, seed = MISSING_SEED
    assert row.loc[(case, method), "n_seeds"] == N_SEEDS - 1
    assert f"{case}/{method}/seed{seed}: missing" in proc.stderr
    case, method, seed = INCOMPLETE_SEED
    assert row.loc[(case, method), "n_seeds"] == N_SEEDS - 1
    assert f"{case}/{method}/seed{seed}: incomplete" in proc.stderr
    assert row.loc[MISSING_METHOD, "n_seeds"] == 0 and np.isnan(row.loc[MISSING_METHOD, "eval_success_mean"])
    markdown = (results / "results.md").read_text()
    assert f"| {MISSING_METHOD[1]} | 0/{N_SEEDS} **missing** |" in markdown
    assert f"{N_SEEDS - 1}/{N_SEEDS} (missing: {MISSING_SEED[2]})" in markdown
    curves = pd.read_csv(results / "curves.csv")
    assert set(curves[(curves.case == MISSING_SEED[0]) & (curves.method == MISSING_SEED[1])].n_seeds) == {N_SEEDS - 1}
    assert not ((curves.case == MISSING_METHOD[0]) & (curves.method == MISSING_METHOD[1])).any()


@pytest.mark.parametrize("case, method", [("hexagon", "mprrl_adaptive"), ("square", "sac")])
def test_curve_recomputed_from_progress_csvs(stage05, case, method):
    root, results, _ = stage05
    runs = sorted((root / "rl" / case / method).glob("seed*/summary.json"))
    assert len(runs) >= 2
    returns, successes = [], []
    for summary in runs:
        p = pd.read_csv(summary.parent / "progress.csv")
        for values, out in ((p["return"].to_numpy(float), returns), (p["success"].to_numpy(float), successes)):
            # trailing moving average, written independently: mean of values[max(0, t-w+1) : t+1]
            out.append([values[max(0, t - SMOOTH + 1): t + 1].mean() for t in range(len(values))])
    returns, successes = np.array(returns), np.array(successes)
    curve = pd.read_csv(results / "curves.csv")
    curve = curve[(curve.case == case) & (curve.method == method)].sort_values("episode")
    assert list(curve.episode) == list(range(EPISODES)) and set(curve.n_seeds) == {len(runs)}
    np.testing.assert_allclose(curve.return_mean, returns.mean(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(curve.return_std, returns.std(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(curve.success_mean, successes.mean(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(curve.success_std, successes.std(0), rtol=1e-9, atol=1e-9)


def test_no_runs_fails_naming_stage04(tmp_path):
    proc = run_stage("05_eval_plots.py", f"artifacts_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                     check=False)
    assert proc.returncode != 0
    assert "04_train_mprrl.py" in proc.stderr
    assert not (tmp_path / "results" / "results.md").exists()


def test_corrupt_checkpoint_fails_naming_the_run_and_writes_nothing(tmp_path):
    """05 reads complete runs' checkpoints (videos, weights): a truncated one is found before any write."""
    from mprrl.infra import artifacts
    run = tmp_path / "rl" / "hexagon" / "spirl" / "seed1"
    write_run(run, "hexagon", "spirl", 1)
    artifacts.save_torch_checked(run / "checkpoint.pt", {"agent": {}})
    (run / "checkpoint.pt").write_bytes((run / "checkpoint.pt").read_bytes()[:-8])  # a node died mid-copy
    proc = run_stage("05_eval_plots.py", f"artifacts_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                     check=False)
    assert proc.returncode != 0 and "do not match" in proc.stderr
    assert "--case hexagon --method spirl --seed 1 --force" in proc.stderr
    assert not (tmp_path / "results").exists()


def test_product_prior_minimises_the_weighted_kl():
    """The waypoint figure's multi-prior (mprrl/learners/sac.product_prior) is argmin_q sum_i w_i KL(q || p_i)."""
    import torch
    from mprrl.learners.nets import gaussian_kl
    from mprrl.learners.sac import product_prior
    torch.manual_seed(0)
    means, log_stds = torch.randn(3, 4, 10), 0.5 * torch.randn(3, 4, 10)
    weights = torch.tensor([0.2, 0.5, 0.3])
    mean, log_std = product_prior(means.transpose(0, 1), log_stds.transpose(0, 1), weights.expand(4, 3))
    mean, log_std = mean.clone().requires_grad_(True), log_std.clone().requires_grad_(True)

    def objective(m, ls):
        return sum(w * gaussian_kl(m, ls, means[i], log_stds[i]) for i, w in enumerate(weights)).sum()

    value = objective(mean, log_std)
    value.backward()  # a minimum of this convex-in-mean, smooth objective: zero gradient ...
    assert mean.grad.abs().max() < 1e-5 and log_std.grad.abs().max() < 1e-5
    with torch.no_grad():  # ... and every nearby point is worse
        for _ in range(20):
            assert objective(mean + 0.05 * torch.randn_like(mean), log_std + 0.05 * torch.randn_like(log_std)) > value
    # equal weights and equal stds: the plain average of the means
    m, _ = product_prior(means.transpose(0, 1), torch.zeros(4, 3, 10), torch.full((4, 3), 1 / 3))
    torch.testing.assert_close(m, means.mean(0))


def test_peg_figures(tmp_path):
    """mprrl/domains/peg/figures.results (the peg's `results`): the waypoint figure and the weights against
    yaw misalignment, from a tiny skill model in the loader's format and a fake adaptive checkpoint on
    the real env."""
    import torch
    from mprrl.infra import artifacts
    from mprrl.learners import nets
    from mprrl.domains.peg import figures
    from mprrl.domains.peg.env import OBS_DIM, OBS_SCALE, PegInHoleEnv
    case = "hexagon"
    prior_shapes = CASES[case]
    torch.manual_seed(0)
    vae = nets.SkillVAE(horizon=10, act_dim=8, latent_dim=4, hidden=[16])
    priors = {name: nets.GaussianMLP(OBS_DIM, 4, [16], in_scale=OBS_SCALE) for name in [*prior_shapes, "pooled"]}
    artifacts.save_torch(tmp_path / "skills" / case / "skill_model.pt", nets.skill_model_blob(vae, priors, prior_shapes))
    run_dir = tmp_path / "rl" / case / "mprrl_adaptive" / "seed0"
    write_run(run_dir, case, "mprrl_adaptive", 0)
    policy = nets.GaussianMLP(OBS_DIM, 4, [8, 8], in_scale=OBS_SCALE)
    # replay rows (yaw offset obs[17], weights): two within 5 deg of a hexagon alignment (1 deg; 63 deg
    # is 3 deg from 60), one at 7 deg, and an episode's first skill (uniform weights: left out)
    yaw = np.radians([1.0, 7.0, 63.0, 25.0])
    w = torch.tensor([[0.6, 0.2, 0.2], [0.2, 0.6, 0.2], [0.2, 0.2, 0.6], [1 / 3, 1 / 3, 1 / 3]])
    obs = torch.zeros(4, OBS_DIM)
    obs[:, 17] = torch.as_tensor(yaw, dtype=torch.float32)
    checkpoint = {"agent": {"policy": policy.state_dict()}, "buffer": {"data": {"obs": obs, "w": w}}, "episode": 3}
    artifacts.save_torch_checked(run_dir / "checkpoint.pt", checkpoint)
    cfg = config.load(overrides={"artifacts_dir": str(tmp_path), "cases": {case: prior_shapes}})
    runs = {(case, "mprrl_adaptive"): [report.runs.read_run(0, run_dir)]}
    lines = figures.results(cfg, runs, tmp_path / "results")

    assert set(lines) == {case}
    assert f"![{case} waypoints](waypoints_{case}.png)" in lines[case]
    assert any(line.startswith("| 0-5 | 2 |") for line in lines[case])  # the misalignment table, below
    png = tmp_path / "results" / f"waypoints_{case}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and matplotlib.image.imread(png).std() > 0.01
    points = pd.read_csv(tmp_path / "results" / "waypoints.csv")
    sources = set(points.source)
    assert set(prior_shapes) | {"pooled (SPiRL)", "multi-prior (uniform w)", "mprrl_adaptive policy"} == sources
    assert all(len(points[points.source == s]) == 11 for s in sources)  # start + H = 10 waypoints
    # recompute one prior's waypoints: the state after reset(seed), its mean z, decoded (closed loop: at that
    # state throughout), accumulated
    env = PegInHoleEnv(case, **CFG.env)
    obs, _ = env.reset(seed=CFG.plots.waypoint_seed)
    env.close()
    with torch.no_grad():
        obs_t = torch.as_tensor(obs)[None]
        states = obs_t[:, None].expand(-1, CFG.skills.horizon, -1)
        actions = vae.decode(priors[prior_shapes[0]](obs_t)[0], states)[0].numpy()
    expected = 1000 * (obs[14:17] + np.vstack([np.zeros(3), np.cumsum(actions[:, :3], 0)]) * CFG.env.max_step_xyz)
    got = points[points.source == prior_shapes[0]].sort_values("waypoint")[["x_mm", "y_mm", "z_mm"]].to_numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-4)

    by_yaw = pd.read_csv(tmp_path / "results" / "weights_by_misalignment.csv")
    assert set(by_yaw.group) == {"mprrl_adaptive"}  # the only adaptive-weight run with a checkpoint here
    by_yaw = by_yaw.set_index("misalignment_deg")
    assert list(by_yaw.n) == [2, 1, 0, 0]
    np.testing.assert_allclose(by_yaw.loc["0-5", [f"w_{p}" for p in prior_shapes]], [0.4, 0.2, 0.4], rtol=1e-6)
    np.testing.assert_allclose(by_yaw.loc["5-10", [f"w_{p}" for p in prior_shapes]], [0.2, 0.6, 0.2], rtol=1e-6)
    assert by_yaw.loc["10-20", [f"w_{p}" for p in prior_shapes]].isna().all()


def waypoint_points(case, yaw_turns, xyz_offsets_mm):
    """Waypoint rows as waypoints.csv holds them: per source a straight descent (offset by its xyz_offsets_mm)
    and a yaw that turns by its yaw_turns (deg) over 10 waypoints."""
    k = np.arange(11)
    return pd.DataFrame([dict(case=case, source=name, waypoint=i, x_mm=-10 + 4 * i + dx, y_mm=6 - 3.7 * i,
                              z_mm=30 - 4 * i, yaw_deg=-64 + turn * i / 10)
                         for (name, turn), dx in zip(yaw_turns.items(), xyz_offsets_mm) for i in k])


def test_waypoints_show_yaw_first_and_one_path_where_the_sources_agree(monkeypatch, tmp_path):
    """The sources' xyz agree (as the peg's decoded skills do, within 0.4 mm): the top view and the height draw
    one path; the yaw comes first, each source's turn in the legend. Where they differ, one path a source."""
    from mprrl.domains.peg import figures
    case, turns = "square", {"circle": -3.6, "hexagon": 13.1, "multi-prior (uniform w)": 6.2}
    cfg = config.load(overrides={"cases": {case: CASES[case]}})
    drawn = captured_figures(monkeypatch, figures)
    figures.draw_waypoints(cfg, case, waypoint_points(case, turns, [0.0, 0.2, 0.1]), tmp_path)
    figures.draw_waypoints(cfg, case, waypoint_points(case, turns, [0.0, 5.0, 0.1]), tmp_path)
    (_, agree), (_, differ) = drawn
    ax_yaw, ax_xy, ax_z = agree.axes
    assert ax_yaw.get_ylabel().startswith("yaw")
    assert [t.get_text() for t in ax_yaw.get_legend().get_texts()] == [
        "circle: turns -3.6 deg", "hexagon: turns +13.1 deg", "multi-prior (uniform w): turns +6.2 deg"]
    paths = lambda ax: [line for line in ax.get_lines() if len(line.get_xdata()) == 11]
    assert len(paths(ax_xy)) == len(paths(ax_z)) == 1 and "within 0.20 mm" in agree._suptitle.get_text()
    assert len(paths(differ.axes[1])) == len(paths(differ.axes[2])) == len(turns)


def test_diagnostics_recomputed_from_progress_csvs(stage05):
    root, results, _ = stage05
    diag = pd.read_csv(results / "diagnostics.csv").set_index(["case", "method"])
    for case, method in [("hexagon", "mprrl_adaptive"), ("square", "spirl"), ("hexagon", "sac")]:
        progress = [pd.read_csv(s.parent / "progress.csv")
                    for s in sorted((root / "rl" / case / method).glob("seed*/summary.json"))]
        row = diag.loc[case, method]
        assert row.n_seeds == len(progress)
        alpha = [p.alpha.to_numpy()[-FINAL:].mean() for p in progress]
        assert row.final_alpha_mean == pytest.approx(np.mean(alpha)) and row.final_alpha_std == pytest.approx(np.std(alpha))
        if method == "sac":
            assert np.isnan(row.final_kl_mean) and np.isnan(row.final_floor_mean)
        else:
            assert row.final_kl_mean == pytest.approx(np.mean([p.kl.to_numpy()[-FINAL:].mean() for p in progress]))
            floor = [p.floor.to_numpy()[-FINAL:].mean() for p in progress]
            assert row.final_floor_mean == pytest.approx(np.mean(floor))
        critic = [np.nanmean(p.critic_loss.to_numpy()[-FINAL:]) for p in progress]
        assert row.final_critic_loss_mean == pytest.approx(np.mean(critic))
        for shape in CASES[case]:
            expected = np.mean([p[f"w_{shape}"].mean() for p in progress]) if registry.METHODS[method].priors == "per_task" else np.nan
            np.testing.assert_allclose(row[f"w_{shape}"], expected, rtol=1e-9)
    assert "| method | alpha | D | floor c | weighted KL | Q |" in (results / "results.md").read_text()


def test_a_truncated_run_table_stops_the_stage_naming_it_and_its_maker(tmp_path):
    for seed in range(N_SEEDS):
        for case in CASES:
            write_run(tmp_path / "rl" / case / "sac" / f"seed{seed}", case, "sac", seed)
    progress = tmp_path / "rl" / "hexagon" / "sac" / "seed1" / "progress.csv"
    progress.write_bytes(progress.read_bytes()[:200])
    proc = run_stage("05_eval_plots.py", f"artifacts_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                     "rl.methods=[sac]", check=False)
    assert proc.returncode != 0 and not (tmp_path / "results" / "results.md").exists()
    line = proc.stderr.strip().splitlines()[-1]
    assert f"corrupt input artifact: {progress}" in line and "04_train_mprrl.py" in line


def test_peer_curve_drawn_beside_sac(tmp_path):
    """bench/peer_sb3.py's runs (artifacts_dir/peer/<case>/sb3_sac/seed<k>/, stage 04's format) join the
    case's figure, curves.csv and results table as `sb3_sac`; a case without peer runs has none."""
    for seed in range(N_SEEDS):
        for case in CASES:
            write_run(tmp_path / "rl" / case / "sac" / f"seed{seed}", case, "sac", seed)
        write_run(tmp_path / "peer" / "hexagon" / "sb3_sac" / f"seed{seed}", "hexagon", "mprrl_uniform", seed)
    proc = run_stage("05_eval_plots.py", f"artifacts_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                     "rl.methods=[sac]", f"plots.smooth_episodes={SMOOTH}")
    assert "sb3_sac" in proc.stdout
    curves = pd.read_csv(tmp_path / "results" / "curves.csv")
    peer = curves[curves.method == "sb3_sac"].sort_values("episode")
    assert set(peer.case) == {"hexagon"} and set(peer.n_seeds) == {N_SEEDS}
    success = np.array([pd.read_csv(tmp_path / "peer" / "hexagon" / "sb3_sac" / f"seed{s}" / "progress.csv")
                        ["success"].to_numpy(float) for s in range(N_SEEDS)])
    smoothed = [[x[max(0, t - SMOOTH + 1): t + 1].mean() for t in range(EPISODES)] for x in success]
    np.testing.assert_allclose(peer.success_mean, np.mean(smoothed, 0), rtol=1e-9, atol=1e-12)
    table = pd.read_csv(tmp_path / "results" / "results.csv")
    assert sorted(zip(table.case, table.method)) == sorted([(c, "sac") for c in CASES] + [("hexagon", "sb3_sac")])
    assert "| sb3_sac |" in (tmp_path / "results" / "results.md").read_text()
    assert matplotlib.image.imread(tmp_path / "results" / "hexagon_curves.png").std() > 0.01


def test_rollout_gifs_on_the_smoke_chain(smoke_chain):
    """Per case one animated GIF, a panel per method, a frame every plots.video_every steps and the last;
    each rollout is stage 04's final evaluation episode (smoke: one evaluation episode, the first seed)."""
    from PIL import Image
    from mprrl.infra import artifacts
    cfg = config.load("smoke")
    assert cfg.rl.eval_episodes == 1  # so the run's last eval_return is the return of this one episode
    results = smoke_chain.upto(5) / "results"
    rollouts = pd.read_csv(results / "rollouts.csv")
    every, width = cfg.plots.video_every, cfg.plots.video_width
    for case in cfg.cases:
        rows = rollouts[rollouts.case == case].set_index("method")
        assert list(rows.index) == list(cfg.rl.methods)
        assert (rows.reset_seed == artifacts.eval_reset_seeds(cfg.seed, 1)[0]).all()
        assert rows.steps.between(1, cfg.env.episode_steps).all()
        assert (rows.frames == -(-rows.steps // every) + 1).all()  # steps 0, k, 2k, ... and the last
        for method, row in rows.iterrows():
            evals = pd.read_csv(smoke_chain.dir / "rl" / case / method / f"seed{row.seed}" / "eval.csv")
            assert row.episode_return == evals.eval_return.iloc[-1], method  # the same episode, bit for bit
        gif = Image.open(results / f"rollout_{case}.gif")
        assert gif.format == "GIF" and gif.is_animated and gif.n_frames == rows.frames.max()
        cols = min(4, len(rows))
        assert gif.size == (cols * width, -(-len(rows) // cols) * (width * 3 // 4))
        gif.seek(gif.n_frames - 1)
        assert np.asarray(gif.convert("RGB")).std() > 10  # a picture, not a blank frame
    markdown = (results / "results.md").read_text()
    assert "rollout_hexagon.gif" in markdown and "waypoints_hexagon.png" in markdown  # the domain's lines too
