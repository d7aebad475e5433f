"""Stages 02 and 03 end to end on the smoke profile: artifacts load with the shared loaders, the
metrics tables have their rows, same seed -> identical weights, the input check, skip on rerun,
and the leak test: nothing of a case but its oracle reads the target shape's demos."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import torch

from mprrl import domains
from mprrl import loading
from mprrl.infra import artifacts
from mprrl import config
from mprrl.learners import nets, skill_fit
from mprrl.infra.artifacts import load_npz
from mprrl.learners.demo_data import split_episodes
from mprrl.learners.weights import next_skill_weights
from conftest import identical, poison_demos, run_stage

CFG = config.load("smoke")
CASE = "hexagon"  # the case the leak and determinism tests rerun alone


@pytest.fixture(scope="module")
def smoke(smoke_chain):
    smoke_chain.upto(3)
    return smoke_chain.dir


def stage_args(folder):
    return ["--profile", "smoke", f"artifacts_dir={folder}"]


def copy_demos(src, dst):
    shutil.copytree(src / "demos", dst / "demos")
    return dst


def test_artifacts_load_with_the_shared_loaders(smoke):
    for case, prior_shapes in CFG.cases.items():
        model = loading.skill_model(smoke / "skills" / case / "skill_model.pt")
        assert model["prior_shapes"] == prior_shapes
        assert set(model["priors"]) == set(prior_shapes) | {"pooled"}
        assert model["horizon"] == CFG.skills.horizon and model["latent_dim"] == CFG.skills.latent_dim
        demo = load_npz(smoke / "demos" / f"{prior_shapes[0]}.npz")
        obs = torch.as_tensor(demo["obs"][:5])
        mean, log_std = model["priors"]["pooled"](obs)
        assert mean.shape == (5, CFG.skills.latent_dim) and torch.isfinite(log_std).all()
        states = obs[:, None].expand(-1, CFG.skills.horizon, -1)  # a closed-loop decoder reads a state per step
        actions = model["vae"].decode(mean, states)
        assert actions.shape == (5, CFG.skills.horizon, 8) and actions.abs().max() <= 1

        bc = loading.bc_policy(smoke / "skills" / case / "bc_policy.pt")
        assert bc.hidden == CFG.skills.bc_hidden and bc.act(obs).shape == (5, 8)

        oracle = loading.skill_model(smoke / "skills" / f"oracle_{case}" / "skill_model.pt")
        assert oracle["prior_shapes"] == [case] and set(oracle["priors"]) == {case}

        disc, shapes = loading.discriminator(smoke / "discriminator" / case / "discriminator.pt")
        assert shapes == prior_shapes
    for target in CFG.card_cases:  # a card-only target has no RL grid, so no bc_sac to start
        assert (smoke / "skills" / target / "skill_model.pt").exists()
        assert not (smoke / "skills" / target / "bc_policy.pt").exists()
        act, nobs = torch.as_tensor(demo["actions"][:10]), torch.as_tensor(demo["next_obs"][:10])
        assert disc(torch.as_tensor(demo["obs"][:10]), act, nobs).shape == (10, len(prior_shapes))
        for mode in ("adaptive", "hardmax", "uniform"):
            w = next_skill_weights(disc, demo["obs"][:10], demo["actions"][:10], demo["next_obs"][:10], mode)
            assert w.shape == (len(prior_shapes),) and abs(w.sum() - 1) < 1e-5


def test_skills_metrics_table(smoke):
    table = pd.read_csv(smoke / "skills" / "metrics.csv", keep_default_na=False, na_values={"value": [""]})
    assert list(table.columns) == ["model", "metric", "prior", "data", "value"]
    targets = config.model_cases(CFG)  # the family card's targets get a model and an oracle too
    assert set(table["model"]) == set(targets) | {f"oracle_{t}" for t in targets}
    for case, prior_shapes in targets.items():
        t = table[table["model"] == case]
        for metric in ("rec_mse", "baseline_mse", "rec_ratio", "kl"):
            assert set(t[t["metric"] == metric]["data"]) == set(prior_shapes) | {"all"}, metric
        nll = t[t["metric"] == "prior_nll"]
        assert set(zip(nll["prior"], nll["data"])) == {(p, d) for p in [*prior_shapes, "pooled", "N(0,I)"]
                                                      for d in prior_shapes}
        assert len(t[t["metric"] == "own_prior_best"]) == len(prior_shapes)
        assert case not in set(t["data"]) and case not in set(t["prior"])  # the target is never scored
        assert np.isfinite(t["value"]).all()
        oracle = table[table["model"] == f"oracle_{case}"]
        assert set(oracle["data"]) - {"all"} == {case}


def test_prior_fit_is_measured_on_training_and_held_out_episodes(smoke):
    """fit_windows.csv: every prior's windows of both splits, the held-out ones exactly split_episodes' held-out
    episodes (disjoint from the training ones); metrics.csv: the fit rows per prior and split, finite."""
    table = pd.read_csv(smoke / "skills" / "metrics.csv", keep_default_na=False, na_values={"value": [""]})
    targets = {**CFG.cases, **CFG.card_cases}
    for model, shapes in [*targets.items(), *((f"oracle_{t}", [t]) for t in targets)]:
        fit = pd.read_csv(smoke / "skills" / model / "fit_windows.csv")
        priors = [*shapes, "pooled"] if len(shapes) > 1 else shapes
        assert set(fit["prior"]) == set(priors) and set(fit["split"]) == {"train", "held"}
        for shape in shapes:
            demo = load_npz(smoke / "demos" / f"{shape}.npz")
            train_eps, held_eps = split_episodes(demo, CFG.skills.held_out_fraction, CFG.seed, shape,
                                               domains.tasks(CFG))
            rows = fit[(fit["prior"] == shape) & (fit["task"] == shape)]
            held, train = set(rows[rows.split == "held"]["episode"]), set(rows[rows.split == "train"]["episode"])
            assert held and train and not held & train
            assert held <= set(held_eps) and train <= set(train_eps)
        assert np.isfinite(fit.drop(columns=["prior", "split", "task"]).to_numpy(float)).all()
        t = table[table["model"] == model]
        for prior in priors:
            for split in ("train", "held"):
                rows = t[(t["prior"] == prior) & t["metric"].str.endswith(f"_{split}")].set_index("metric")["value"]
                assert {f"fit_nll_{split}", f"fit_windows_{split}", f"fit_yaw_windows_{split}"} <= set(rows.index)
                assert np.isfinite(rows[f"fit_nll_{split}"]) and rows[f"fit_windows_{split}"] > 0
                if rows[f"fit_yaw_windows_{split}"] > 0:  # the agreement is defined where a window counts
                    assert 0 <= rows[f"fit_yaw_agree_{split}"] <= 1 and 0 <= rows[f"replay_yaw_agree_{split}"] <= 1


def test_discriminator_metrics_and_confusion(smoke):
    table = pd.read_csv(smoke / "discriminator" / "metrics.csv", keep_default_na=False, na_values={"value": [""]})
    assert list(table.columns) == ["model", "case", "metric", "data", "value"]
    assert set(table["model"]) == {m for c in CFG.cases for m in (c, f"{c}_dynamics")}
    for model, t in table.groupby("model"):
        case = t["case"].iloc[0]
        prior_shapes = CFG.cases[case]
        acc = t[t["metric"] == "accuracy"].set_index("data")["value"]
        assert set(acc.index) == set(prior_shapes) | {"all", "contact", "free"}
        assert acc.drop(["contact", "free"]).between(0, 1).all()
        confusion = pd.read_csv(smoke / "discriminator" / model / "confusion.csv").set_index("true")
        assert list(confusion.index) == list(confusion.columns) == prior_shapes
        n_held = t[t["metric"] == "held_out_transitions"]["value"].item()
        assert confusion.values.sum() == n_held
        # per-class accuracy is the confusion diagonal over its row
        for shape in prior_shapes:
            assert acc[shape] == pytest.approx(confusion.loc[shape, shape] / confusion.loc[shape].sum())
        assert (smoke / "discriminator" / model / "confusion.png").read_bytes()[:4] == b"\x89PNG"


def test_rerun_skips_up_to_date_models(smoke, smoke_chain):
    before = (smoke / "skills" / CASE / "skill_model.pt").stat().st_mtime_ns
    # stages rerun in the shared folder: no other test worker builds in it meanwhile
    with smoke_chain.lock(2), smoke_chain.lock(3):
        out = run_stage("02_train_vae_priors.py", *stage_args(smoke)).stdout
        assert out.count("up to date") == 2 * len(CFG.cases) + 2 * len(CFG.card_cases)  # the card's models too
        assert (smoke / "skills" / CASE / "skill_model.pt").stat().st_mtime_ns == before
        out = run_stage("03_train_discriminator.py", *stage_args(smoke)).stdout
    assert out.count("up to date") == 2 * len(CFG.cases)  # demo-trained and dynamics discriminators


def test_same_seed_same_weights_alone_or_not(smoke, tmp_path):
    """--case alone in a fresh folder reproduces the full run bit for bit (and its metrics)."""
    folder = copy_demos(smoke, tmp_path)
    run_stage("02_train_vae_priors.py", *stage_args(folder), "--case", CASE)
    run_stage("03_train_discriminator.py", *stage_args(folder), "--case", CASE)
    for rel in [f"skills/{CASE}/skill_model.pt", f"skills/{CASE}/bc_policy.pt",
                f"skills/oracle_{CASE}/skill_model.pt", f"discriminator/{CASE}/discriminator.pt",
                f"discriminator/{CASE}_dynamics/discriminator.pt"]:
        assert identical(smoke / rel, folder / rel), rel
    for rel in [f"skills/{CASE}/metrics.csv", f"discriminator/{CASE}/metrics.csv"]:
        assert (smoke / rel).read_text() == (folder / rel).read_text(), rel
    assert not (folder / "skills" / "metrics.csv").exists()  # not every model is trained there


def test_the_kept_restart_is_the_one_whose_worst_prior_is_best():
    """P2's numbers (case square, salts '', b, c: circle, hexagon, triangle): the worst prior decides, the first of
    equals is kept, and where every restart ties restart 0 (the single training) stays."""
    rows = [(r, p, v) for r, values in enumerate([(.98, .92, .54), (.92, .96, .88), (.90, .94, .88)])
            for p, v in zip(("circle", "hexagon", "triangle"), values)]
    table = pd.DataFrame(rows, columns=["restart", "prior", "success"])
    chosen, worst = skill_fit.best_restart(table)
    assert chosen == 1 and worst.tolist() == [.54, .88, .88]
    assert skill_fit.best_restart(table.assign(success=0.0))[0] == 0


def test_selection_episodes_are_none_of_the_evaluation_episodes():
    seeds = artifacts.selection_reset_seeds(0, 200)
    assert len(set(seeds)) == 200
    assert not set(seeds) & set(artifacts.eval_reset_seeds(0, artifacts.SELECTION_AVOIDS))
    assert seeds == artifacts.selection_reset_seeds(0, 200)  # fixed: every model is judged on the same episodes


def test_restarts_keep_restart_zero_unless_another_is_better(smoke, tmp_path):
    """The smoke chain trains each peg model twice (peg smoke: skills.model_restarts 2) and keeps the better by
    rollouts of its own priors (restarts.csv). Restart 0 is the single training: model_restarts = 1 in a fresh
    folder gives its bytes, so the kept model equals it exactly when restart 0 was kept. BC is trained once."""
    assert CFG.skills.model_restarts == 2
    folder = copy_demos(smoke, tmp_path)
    run_stage("02_train_vae_priors.py", *stage_args(folder), "--case", CASE, "skills.model_restarts=1")
    for name, priors in ((CASE, CFG.cases[CASE]), (f"oracle_{CASE}", [CASE])):
        table = artifacts.read_csv(smoke / "skills" / name / "restarts.csv", "02_train_vae_priors.py")
        assert sorted(set(table["prior"])) == sorted(priors) and sorted(set(table["restart"])) == [0, 1]
        chosen = skill_fit.best_restart(table)[0]
        assert set(table.loc[table["chosen"], "restart"]) == {chosen}
        assert identical(smoke / "skills" / name / "skill_model.pt",
                         folder / "skills" / name / "skill_model.pt") == (chosen == 0), name
        assert not (folder / "skills" / name / "restarts.csv").exists()
    assert identical(smoke / "skills" / CASE / "bc_policy.pt", folder / "skills" / CASE / "bc_policy.pt")


def test_target_demos_never_leak_into_a_case(smoke, tmp_path):
    """Poison the target's demos and probe episodes: the case's VAE, priors, BC policy and both
    discriminators are bit-identical, its oracle changes. With the target's demo and probe files
    deleted, stage 03 still trains both of the case's discriminators."""
    folder = copy_demos(smoke, tmp_path)
    probe_stats = json.loads((folder / "demos" / f"probe_{CASE}.json").read_text())
    # the probe files poisoned below are the sweep probe's (smoke inherits the default demos.probe)
    assert probe_stats["settings"]["demos"]["probe"] == CFG.demos.probe == "sweep"
    poison_demos(folder, [CASE, f"probe_{CASE}"])
    run_stage("02_train_vae_priors.py", *stage_args(folder), "--case", CASE)
    for rel in [f"skills/{CASE}/skill_model.pt", f"skills/{CASE}/bc_policy.pt"]:
        assert identical(smoke / rel, folder / rel), f"{rel} changed when the target's demos changed"
    rel = f"skills/oracle_{CASE}/skill_model.pt"
    assert not identical(smoke / rel, folder / rel), "the oracle should be trained on the target's demos"

    (folder / "demos" / f"{CASE}.npz").unlink()
    (folder / "demos" / f"probe_{CASE}.npz").unlink()
    run_stage("03_train_discriminator.py", *stage_args(folder), "--case", CASE)
    for rel in [f"discriminator/{CASE}/discriminator.pt", f"discriminator/{CASE}_dynamics/discriminator.pt"]:
        assert identical(smoke / rel, folder / rel), rel
    proc = run_stage("02_train_vae_priors.py", *stage_args(folder), "--case", CASE, check=False)
    assert proc.returncode != 0 and f"{CASE}.npz" in proc.stderr + proc.stdout  # only the oracle needs it


@pytest.mark.parametrize("script", ["02_train_vae_priors.py", "03_train_discriminator.py"])
def test_missing_demos_named_with_their_stage(tmp_path, script):
    proc = run_stage(script, *stage_args(tmp_path), check=False)
    message = proc.stderr + proc.stdout
    assert proc.returncode != 0
    assert "demos/circle.npz" in message and "01_collect_demos.py" in message
    assert not any((tmp_path / d).exists() for d in ("skills", "discriminator"))  # nothing written first
