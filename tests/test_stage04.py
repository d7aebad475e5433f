"""Stage 04 end to end on the smoke profile: every method runs with ONLY the artifacts it may use
(the no-leak rule of SPEC section 1), its tables have the specified columns, task weights are
proper, a stopped run resumes to the same numbers as an uninterrupted one, reruns are skipped."""
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from mprrl import domains
from mprrl import loading
from mprrl import methods as registry
from mprrl.infra import artifacts
from mprrl.tools import cluster
from mprrl import config
from mprrl.learners import nets, rollout
from conftest import ROOT, isolated_artifacts, run_stage, stage04

CASE = "hexagon"  # one case keeps the suite fast; --list-runs covers both
PRIORS = ["circle", "square", "triangle"]
METHODS = list(config.load("smoke").rl.methods)  # the peg's smoke grid: every method the peg has
SKILLS, ORACLE, BC = f"skills/{CASE}/skill_model.pt", f"skills/oracle_{CASE}/skill_model.pt", f"skills/{CASE}/bc_policy.pt"
DISCRIMINATOR = {"demos": f"discriminator/{CASE}/discriminator.pt",
                 "dynamics": f"discriminator/{CASE}_dynamics/discriminator.pt"}
YAW_TABLE = f"gates/{CASE}/yaw_oracle.csv"  # the peg's oracle weights (stage 03b): every per-task method logs them
# What each method may read on the peg (relative to artifacts_dir), written out by hand; nothing else is present
# when it runs. The per-task methods read the yaw table for w_oracle_agreement, the oracle rows for their weights.
ALLOWED = {
    "mprrl_adaptive": [SKILLS, DISCRIMINATOR["demos"], YAW_TABLE],
    "mprrl_hardmax": [SKILLS, DISCRIMINATOR["demos"], YAW_TABLE],
    "mprrl_uniform": [SKILLS, YAW_TABLE],
    "mprrl_adaptive_pp": [SKILLS, DISCRIMINATOR["demos"], YAW_TABLE],
    "mprrl_hardmax_pp": [SKILLS, DISCRIMINATOR["demos"], YAW_TABLE],
    "mprrl_uniform_pp": [SKILLS, YAW_TABLE],
    "mprrl_adaptive_dyn": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_adaptive_dyn_pp": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_bayes_w": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_oracle_w": [SKILLS, YAW_TABLE],  # the maze: its geometry (code, no artifact)
    "mprrl_oracle_w_wps": [SKILLS, YAW_TABLE],
    "spirl": [SKILLS],
    "spirl_oracle": [ORACLE],
    "sac": [],
    "bc_sac": [BC],
    "mprrl_uniform_wps": [SKILLS, YAW_TABLE],
    "mprrl_adaptive_wps": [SKILLS, DISCRIMINATOR["demos"], YAW_TABLE],
    "mprrl_evidence_w": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_learned_w": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_evidence_w_wps": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_critic_w": [SKILLS, YAW_TABLE],  # the critic is the run's own
    "aspire": [SKILLS, YAW_TABLE],
    "mprrl_bayes_w_wps": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_learned_w_wps": [SKILLS, DISCRIMINATOR["dynamics"], YAW_TABLE],
    "mprrl_critic_w_wps": [SKILLS, YAW_TABLE],
    "aspire_wps": [SKILLS, YAW_TABLE],
}
WPS = [m for m in METHODS if registry.METHODS[m].start == "weighted_prior"]  # log kl_weighted_prior too
def progress_columns(method):
    """progress.csv's columns before the learner's: the weights (NaN but per-task) and, the peg having oracle weights,
    their agreement with the oracle's (NaN but per-task); the weighted-prior start its distance to pi*."""
    return ["episode", "env_steps", "return", "success", "insertion_depth"] + [f"w_{s}" for s in PRIORS] + \
        ["w_oracle_agreement", "alpha", "kl"] + (["kl_weighted_prior"] if method in WPS else [])
LEARNER_COLUMNS = {"skill": ["critic_loss", "q", "actor_loss", "divergence", "floor"],
                   "flat": ["critic_loss", "q", "actor_loss", "entropy"]}


def test_the_smoke_grids_are_every_method():
    assert sorted(METHODS) == sorted(registry.RL_METHODS) == sorted(ALLOWED)
    assert config.load("smoke", ["domain=maze"]).rl.methods == METHODS


def maze_allowed(method):
    """ALLOWED[method] on the maze's case T: the same models; its oracle reads no artifact."""
    return [f.replace(CASE, "T") for f in ALLOWED[method] if f != YAW_TABLE]


@pytest.fixture(scope="module")
def method_runs(smoke_chain, tmp_path_factory):
    """Each method run once on the smoke profile in an artifacts dir holding only its allowed inputs. Methods
    allowed the same inputs share a dir and one stage-04 process (runs in one process equal each run alone:
    tests/test_quiet_run.py), which saves a process start (torch, its optimiser's compiler) per method."""
    src = smoke_chain.upto(3.5)  # 03b: the yaw table
    groups = {}
    for method in METHODS:
        groups.setdefault(tuple(ALLOWED[method]), []).append(method)
    dirs = {}
    for i, (files, methods) in enumerate(groups.items()):
        art = isolated_artifacts(src, tmp_path_factory.mktemp(f"inputs{i}"), files)
        assert not (art / "demos").exists()
        stage04(art, "--case", CASE, "--seed", "0", overrides=[f"rl.methods=[{', '.join(methods)}]"])
        dirs.update({m: art / "rl" / CASE / m / "seed0" for m in methods})
    return dirs


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_with_only_its_allowed_artifacts(method_runs, method):
    run = method_runs[method]
    for name in ["progress.csv", "eval.csv", "config.yaml", "checkpoint.pt", "summary.json"]:
        assert (run / name).exists(), name
    progress = pd.read_csv(run / "progress.csv")
    learner = registry.METHODS[method].learner
    learns = registry.METHODS[method].weights == "aspire"  # the weight module's own loss and lambda_t
    assert list(progress.columns) == progress_columns(method) + LEARNER_COLUMNS[learner] + \
        (["weight_loss", "weight_lambda"] if learns else [])
    updated = progress["episode"] >= 1  # smoke: warm-up 1 episode, then updates in every episode
    if learns:  # lambda falls linearly from rl.aspire_lambda, one step per update
        assert (np.diff(progress.loc[updated, "weight_lambda"]) < 0).all()
        assert (progress.loc[updated, "weight_lambda"] <= config.load("smoke").rl.aspire_lambda).all()
        assert progress.loc[updated, "weight_loss"].notna().all()
        assert progress.loc[~updated, "weight_loss"].isna().all()
    assert progress.loc[updated, LEARNER_COLUMNS[learner]].notna().all().all()
    assert progress.loc[~updated, LEARNER_COLUMNS[learner]].isna().all().all()
    if learner == "skill":
        assert (progress.loc[updated, "floor"] >= -1e-5).all()
        if registry.METHODS[method].priors != "per_task":  # one prior: no floor
            np.testing.assert_allclose(progress.loc[updated, "floor"], 0.0, atol=1e-5)
    summary = json.loads((run / "summary.json").read_text())
    assert len(progress) == summary["episodes"] > 0
    assert progress["episode"].tolist() == list(range(len(progress)))
    assert (np.diff(progress["env_steps"]) > 0).all() and progress["env_steps"].iloc[-1] == summary["env_steps"]
    assert set(progress["success"].unique()) <= {0, 1}
    assert (progress["alpha"] > 0).all()
    evals = pd.read_csv(run / "eval.csv")
    assert list(evals.columns) == ["episode", "env_steps", "eval_success_rate", "eval_return"]
    assert len(evals) >= 1 and evals["eval_success_rate"].between(0, 1).all()
    assert summary["final_eval_success_rate"] == evals["eval_success_rate"].iloc[-1]
    w = progress[[f"w_{s}" for s in PRIORS]]
    if registry.METHODS[method].priors == "per_task":
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
        assert progress["kl"].notna().all() and progress["w_oracle_agreement"].between(0, 1).all()
    else:
        assert w.isna().all().all() and progress["w_oracle_agreement"].isna().all()  # no weights over the priors
    if method in ("sac", "bc_sac"):
        assert progress["kl"].isna().all()


# Digests of the smoke run of mprrl_adaptive (hexagon, seed 0) on main's code before the weighted-prior start was
# added (commit ef9b1c4, measured on a `git archive` copy of it, on this machine's CPU under the pinned numerics,
# with the peg's smoke skills.batch_size=64 of today's params.yaml as an override): the paper's rows keep their
# code path and their numbers, byte for byte.
MAIN_DIGESTS = {"progress.csv": "e113a6cf288639720fd75ce96a5580fb0964844639d8ba33ac69c46a899319d9",
                "eval.csv": "da94eb350ba7b1c9bff064441337a546b0b26fc0170e9f4bb0b109a946f4ce00"}


def test_the_paper_rows_give_the_numbers_of_main(method_runs):
    """Byte for byte, but for the column the peg's oracle weights added (w_oracle_agreement: a diagnostic, read only)."""
    run = method_runs["mprrl_adaptive"]
    progress = without_column((run / "progress.csv").read_text(), "w_oracle_agreement")
    assert hashlib.sha256(progress.encode()).hexdigest() == MAIN_DIGESTS["progress.csv"]
    assert hashlib.sha256((run / "eval.csv").read_bytes()).hexdigest() == MAIN_DIGESTS["eval.csv"]


@pytest.mark.parametrize("method", WPS)
def test_the_weighted_prior_start_starts_at_the_weighted_prior(method_runs, method):
    """Before the first update (the warm-up episode) pi is pi* exactly: the KL to the weighted prior is 0; after it
    the residual has moved, a little. The policy's MLP is the residual of rl.residual_hidden, last layer moved."""
    progress = pd.read_csv(method_runs[method] / "progress.csv")
    assert progress["kl_weighted_prior"].iloc[0] == 0.0
    assert (progress["kl_weighted_prior"].iloc[1:] > 0).all() and (progress["kl_weighted_prior"] < 1.0).all()
    state = torch.load(method_runs[method] / "checkpoint.pt", weights_only=False)["agent"]["policy"]
    hidden = config.load("smoke").rl.residual_hidden
    assert [state[f"net.net.{2 * i}.weight"].shape[0] for i in range(len(hidden))] == hidden
    assert state[f"net.net.{2 * len(hidden)}.weight"].abs().max() > 0


@pytest.mark.parametrize("method", WPS)
def test_stage05s_actor_of_the_weighted_prior_start_is_stage04s_evaluation(method_runs, method):
    """rollout.deterministic_actor rebuilds the policy and tracks the weights as stage 04 does: its episode on the
    evaluation seed has the return stage 04's last evaluation logged (smoke: one episode)."""
    run = method_runs[method]
    cfg = config.load("smoke", [f"artifacts_dir={run.parents[3]}"])
    skill_model = loading.skill_model(run.parents[3] / SKILLS)
    act = rollout.deterministic_actor(loading.checkpoint(run / "checkpoint.pt"), registry.METHODS[method], skill_model,
                                      registry.weighted_prior_rule(cfg, CASE, method))
    env = domains.get(cfg.domain).make_env(CASE, cfg.env)
    ep = rollout.episode(env, act, artifacts.eval_reset_seeds(cfg.seed, 1)[0])
    last = pd.read_csv(run / "eval.csv").iloc[-1]
    assert ep["return"] == pytest.approx(last["eval_return"], abs=1e-9) and ep["success"] == last["eval_success_rate"]
    assert registry.weighted_prior_rule(cfg, CASE, "mprrl_adaptive") is None  # a prior-copy start needs no weights


@pytest.mark.parametrize("method", [m for m in METHODS if registry.METHODS[m].weights])
def test_weights_stored_in_replay(method_runs, method):
    """Every stored weight vector sums to 1; hardmax is one-hot (uniform only at an episode's start)."""
    buf = torch.load(method_runs[method] / "checkpoint.pt", weights_only=False)["buffer"]["data"]
    w, next_w = buf["w"].numpy(), buf["next_w"].numpy()
    assert len(w) > 0
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-5)
    np.testing.assert_allclose(next_w.sum(1), 1.0, atol=1e-5)
    is_uniform = lambda x: np.all(np.abs(x - 1 / 3) < 1e-6, axis=1)
    is_onehot = lambda x: np.all((np.abs(x) < 1e-6) | (np.abs(x - 1) < 1e-6), axis=1) & (np.abs(x.sum(1) - 1) < 1e-6)
    if registry.METHODS[method].weights == "hardmax":
        assert is_onehot(next_w).all()
        assert (is_onehot(w) | is_uniform(w)).all() and is_onehot(w).any()
    elif registry.METHODS[method].weights == "uniform":
        assert is_uniform(w).all() and is_uniform(next_w).all()
    elif registry.METHODS[method].weights == "oracle":  # the yaw table's choice at each stored state
        cfg = config.load("smoke", [f"artifacts_dir={method_runs[method].parents[3]}"])
        weights_of = domains.get("peg").oracle_weights(cfg, CASE)
        np.testing.assert_array_equal(next_w, np.stack([weights_of(o) for o in buf["next_obs"].numpy()]))
    else:
        assert not is_uniform(next_w).all()  # adaptive: the discriminator moves the weights


def test_missing_input_names_the_artifact_and_its_stage(tmp_path):
    proc = run_stage("04_train_mprrl.py", "--profile", "smoke", f"artifacts_dir={tmp_path}", "--case", CASE,
                     "--method", "mprrl_adaptive", "--seed", "0", check=False)
    assert proc.returncode != 0
    assert "skill_model.pt" in proc.stderr + proc.stdout and "02_train_vae_priors.py" in proc.stderr + proc.stdout


def test_list_runs_prints_only_the_runs():
    proc = run_stage("04_train_mprrl.py", "--list-runs", "--profile", "smoke")
    lines = proc.stdout.split()
    assert lines and all(re.fullmatch(r"(hexagon|square)/[a-z_]+/seed\d+", x) for x in lines)
    assert len(lines) == 2 * len(METHODS) * 1  # smoke: 1 seed
    proc = run_stage("04_train_mprrl.py", "--list-runs", "--profile", "smoke", "rl.seeds=2", "--case", "square",
                     "--method", "spirl")
    assert proc.stdout.split() == ["square/spirl/seed0", "square/spirl/seed1"]


def patched_stage04(patch, art, *args):
    """Stage 04 on the smoke profile with `patch` (Python) run first in its process."""
    code = (f"import runpy, sys; {patch}; sys.argv = ['04_train_mprrl.py'] + sys.argv[1:]; "
            f"runpy.run_path({str(ROOT / '04_train_mprrl.py')!r}, run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code, "--profile", "smoke", f"artifacts_dir={art}", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_a_privileged_or_unknown_weight_rule_is_a_config_error_and_writes_nothing(tmp_path):
    """In a domain without oracle_weights (the peg with its hook taken out), mprrl_oracle_w stops with exit 2 (from
    --method or rl.methods, and on --list-runs) before anything is written; so does a method whose weight rule
    mprrl/learners/weights.py lacks."""
    art = tmp_path / "art"
    no_oracle = ("import mprrl.domains.peg.domain as d, mprrl.domains.peg.schema as s; del d.oracle_weights, d.oracle_inputs; "
                 "s.ORACLE_WEIGHTS = False")
    for extra in [["--case", CASE, "--method", "mprrl_oracle_w"], ["rl.methods=[mprrl_adaptive, mprrl_oracle_w]"],
                  ["--list-runs", "--method", "mprrl_oracle_w"]]:
        proc = patched_stage04(no_oracle, art, *extra)
        assert proc.returncode == 2, proc.stderr
        assert "config error" in proc.stderr and "oracle" in proc.stderr and "peg" in proc.stderr
        assert not art.exists()
    # an unknown rule: a method whose spec names one (patched into METHODS before the stage runs)
    proc = patched_stage04("import dataclasses; from mprrl.methods import METHODS as M; "
                           "M['mprrl_bayes_w'] = dataclasses.replace(M['mprrl_bayes_w'], weights='bayse')", art,
                           "--case", CASE, "--method", "mprrl_bayes_w")
    assert proc.returncode == 2, proc.stderr
    assert "config error" in proc.stderr and "unknown weight rule 'bayse'" in proc.stderr
    assert not art.exists()


def test_the_peg_oracle_acts_with_its_yaw_tables_choice(smoke_chain, tmp_path):
    """A yaw table whose best prior is square in [-15, 15) and triangle elsewhere (written by hand, with its
    digest): the oracle row's weights are that choice at each skill's start, one-hot there (uniform only where the peg
    has turned past the measured +-90 degrees); the table's bytes are in the run's fingerprint."""
    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path, [SKILLS, YAW_TABLE])
    table = artifacts.read_csv(art / YAW_TABLE)
    table["best"] = np.where(table.yaw_lo_deg.isin([-15, 0]), "square", "triangle")
    artifacts.save_csv(art / YAW_TABLE, table, checked=True)
    stage04(art, "--case", CASE, "--method", "mprrl_oracle_w", "--seed", "0")
    cfg = config.load("smoke", [f"artifacts_dir={art}"])
    buf = torch.load(art / "rl" / CASE / "mprrl_oracle_w" / "seed0" / "checkpoint.pt", weights_only=False)["buffer"]
    obs, w = buf["data"]["obs"].numpy(), buf["data"]["w"].numpy()
    yaw = np.degrees(obs[:, 17])
    inside = (yaw >= -90) & (yaw < 90)
    expected = np.where((yaw >= -15) & (yaw < 15), 1, 2)  # square, triangle
    np.testing.assert_array_equal(w[inside], np.eye(3, dtype=np.float32)[expected[inside]])
    np.testing.assert_allclose(w[~inside], 1 / 3)
    assert inside.any()
    stamp = cluster.load_stage().run_fingerprint(cfg, CASE, "mprrl_oracle_w", 0)
    table["best"] = "triangle"
    artifacts.save_csv(art / YAW_TABLE, table, checked=True)
    assert cluster.load_stage().run_fingerprint(cfg, CASE, "mprrl_oracle_w", 0) != stamp


def test_the_peg_oracle_without_its_yaw_table_names_stage_03b_and_writes_nothing(smoke_chain, tmp_path):
    art = isolated_artifacts(smoke_chain.upto(3), tmp_path, [SKILLS])
    proc = stage04(art, "--case", CASE, "--method", "mprrl_oracle_w", "--seed", "0", check=False)
    assert proc.returncode != 0
    assert "yaw_oracle.csv" in proc.stderr + proc.stdout and "03b_check_gates.py" in proc.stderr + proc.stdout
    assert not (art / "rl").exists()


def stopped_and_resumed(chain, root, methods, case=CASE, domain_args=(), force=False):
    """The runs of `methods` (seed 0 of `case`) three times over, each time in one stage-04 process:
    uninterrupted, then from scratch stopped with --stop-after-episodes 2, then resumed (with --force: it restarts
    only complete runs). Returns {method: (run dir, the uninterrupted files and summary, what the stop left)};
    the artifacts dir holds the models every method of the group may read; the last invocation's args too."""
    files = dict.fromkeys(f for m in methods for f in (ALLOWED[m] if case == CASE else maze_allowed(m)))
    art = isolated_artifacts(chain.upto(3.5), root, files)
    overrides = [*domain_args, "rl.episodes=4", f"rl.methods=[{', '.join(methods)}]"]
    args = ["--case", case, "--seed", "0"]
    runs = {m: art / "rl" / case / m / "seed0" for m in methods}
    stage04(art, *args, overrides=overrides)
    full = {m: ({f: (run / f).read_bytes() for f in ["progress.csv", "eval.csv"]},
                json.loads((run / "summary.json").read_text())) for m, run in runs.items()}
    shutil.rmtree(art / "rl")
    shutil.rmtree(art / "results")  # the run store too: it would count the runs as done

    out = stage04(art, *args, "--stop-after-episodes", "2", overrides=overrides).stdout
    assert out.count("stopped after 2 episodes") == len(methods)
    stop = {m: dict(summary=(run / "summary.json").exists(), checkpoint=(run / "checkpoint.pt").exists(),
                    rows=len(pd.read_csv(run / "progress.csv"))) for m, run in runs.items()}
    out = stage04(art, *args, *(["--force"] if force else []), overrides=overrides).stdout
    assert out.count("resuming from checkpoint at episode 2") == len(methods)
    return {m: (run, *full[m], stop[m]) for m, run in runs.items()}, (art, args, overrides)


def check_resumed_equals_uninterrupted(run, full, full_summary, stop):
    assert stop == dict(summary=False, checkpoint=True, rows=2)  # the stopped run: 2 episodes, no summary
    for f, data in full.items():
        assert (run / f).read_bytes() == data, f
    summary = json.loads((run / "summary.json").read_text())
    timing = {"wall_time_s", "env_steps_per_s"}
    assert {k: v for k, v in summary.items() if k not in timing} == \
           {k: v for k, v in full_summary.items() if k not in timing}


RESUMED = ["mprrl_adaptive", "mprrl_bayes_w", "sac", "mprrl_adaptive_wps", "mprrl_learned_w",
           "mprrl_evidence_w_wps", "mprrl_critic_w_wps", "aspire_wps"]


@pytest.fixture(scope="module")
def resumed_runs(smoke_chain, tmp_path_factory):
    return stopped_and_resumed(smoke_chain, tmp_path_factory.mktemp("resumed"), RESUMED, force=True)


@pytest.mark.parametrize("method", RESUMED)
def test_resume_after_stop_equals_uninterrupted_run(resumed_runs, method):
    check_resumed_equals_uninterrupted(*resumed_runs[0][method])


def test_a_complete_run_is_skipped_and_force_reruns_it_to_the_same_numbers(resumed_runs):
    (art, args, overrides), (run, full, *_) = resumed_runs[1], resumed_runs[0]["mprrl_adaptive"]
    args = [*args, "--method", "mprrl_adaptive"]
    mtime = os.stat(run / "summary.json").st_mtime_ns
    out = stage04(art, *args, overrides=overrides).stdout
    assert "skipped" in out and os.stat(run / "summary.json").st_mtime_ns == mtime
    stage04(art, *args, "--force", overrides=overrides)
    assert (run / "progress.csv").read_bytes() == full["progress.csv"]


def test_rerun_redoes_a_run_only_when_its_settings_change(smoke_chain, tmp_path):
    # make hands a run back to the stage whenever params.yaml is newer; the run's fingerprint decides.
    art = isolated_artifacts(smoke_chain.upto(3), tmp_path, ALLOWED["sac"])
    args = ["--case", CASE, "--method", "sac", "--seed", "0"]
    summary = art / "rl" / CASE / "sac" / "seed0" / "summary.json"
    stage04(art, *args, overrides=["rl.episodes=2"])
    mtime = summary.stat().st_mtime_ns
    out = stage04(art, *args, overrides=["rl.episodes=2", "plots.dpi=60", "rl.seeds=2"]).stdout
    assert "up to date; skipped" in out and summary.stat().st_mtime_ns == mtime  # not the run's settings
    out = stage04(art, *args, overrides=["rl.episodes=2", "rl.tau=0.01"]).stdout
    assert "skipped" not in out and summary.stat().st_mtime_ns != mtime  # the run's own settings
    assert json.loads(summary.read_text())["episodes"] == 2


def test_the_peg_smoke_chain_runs_a_closed_loop_decoder(smoke_chain):
    """The peg's default (and so smoke) skill decoder is closed loop (skills.decoder), so every stage-04 run of
    the smoke chain acts through it step by step; the maze keeps the open-loop one (tests/test_e2e_maze.py)."""
    assert config.load("smoke").skills.decoder == "closed_loop"
    vae = torch.load(smoke_chain.upto(2) / SKILLS, weights_only=False)["vae"]
    assert vae["kwargs"]["obs_dim"] == 19 and "obs_scale" in vae["state_dict"]


@pytest.fixture(scope="module")
def maze_resumed_runs(maze_smoke_chain, tmp_path_factory):
    return stopped_and_resumed(maze_smoke_chain, tmp_path_factory.mktemp("maze_resumed"),
                               ["mprrl_oracle_w", "mprrl_evidence_w"], case="T", domain_args=["domain=maze"])[0]


@pytest.mark.parametrize("method", ["mprrl_oracle_w", "mprrl_evidence_w"])
def test_resume_with_the_maze_oracle_weights_equals_uninterrupted_run(maze_resumed_runs, method):
    """The privileged rule's run (its weights one-hot, from the ball's room) resumes to the same numbers too, and so
    does evidence-to-go's (its net reads the maze's weight_features, the position); both log w_oracle_agreement."""
    run = maze_resumed_runs[method][0]
    check_resumed_equals_uninterrupted(*maze_resumed_runs[method])
    ckpt = torch.load(run / "checkpoint.pt", weights_only=False)
    w = ckpt["buffer"]["data"]["next_w"].numpy()
    agreement = pd.read_csv(run / "progress.csv")["w_oracle_agreement"]
    if method == "mprrl_oracle_w":
        assert ((w == 0) | (w == 1)).all() and (w.sum(1) == 1).all()
        assert (agreement == 1.0).all()  # the oracle agrees with itself
    else:
        assert ckpt["rule"]["net"]["0.weight"].shape[1] == 2 and len(ckpt["rule"]["inputs"]) > 0
        assert agreement.between(0, 1).all() and agreement.iloc[0] == pytest.approx(1 / 3)  # uniform at first


def test_a_learning_rules_batches_get_todays_weights_and_the_papers_keep_theirs():
    """stage 04's replay_batch: with a learning rule a batch's w and next_w are the rule's w(s), w(s') now; without
    one the stored weights; the same rows either way (one draw of torch's RNG)."""
    from mprrl.learners import sac, weights
    stage = cluster.load_stage()
    disc = nets.Discriminator(4, 2, 3, [8])
    rule = weights.make_rule("evidence", 3, discriminator=disc, net=weights.net_settings(
        config.load("smoke", ["domain=maze"]).rl, np.ones(4, np.float32), seed=1))
    with torch.no_grad():
        rule.net[-1].bias.copy_(torch.tensor([1.0, 0.0, -1.0]))  # a trained net's w(s), away from uniform
        rule.net[-1].weight.normal_()
    buffer = sac.ReplayBuffer(50, {"obs": (4,), "next_obs": (4,), "w": (3,), "next_w": (3,)})
    for i in range(50):
        buffer.add(obs=torch.randn(4), next_obs=torch.randn(4), w=torch.full((3,), 1 / 3), next_w=torch.eye(3)[i % 3])
    torch.manual_seed(0)
    fresh = stage.replay_batch(buffer, 16, rule)
    torch.manual_seed(0)
    stored = stage.replay_batch(buffer, 16)
    assert torch.equal(fresh["obs"], stored["obs"])
    torch.testing.assert_close(fresh["w"], rule.weights_at(fresh["obs"]))
    torch.testing.assert_close(fresh["next_w"], rule.weights_at(fresh["next_obs"]))
    assert not torch.allclose(fresh["w"], stored["w"]) and torch.equal(stored["w"], torch.full((16, 3), 1 / 3))


def test_fingerprints_cover_each_rules_settings_and_code():
    """The Bayes filter's settings reach its method's fingerprint and no other's, the learned state weights' theirs;
    the oracle's code (the maze's domain.py: region_prior) is hashed for the per-task methods (the oracle's weights,
    and every per-task method's w_oracle_agreement) and not for the others."""
    stage = cluster.load_stage()
    cfg, other = config.load("smoke", ["domain=maze"]), config.load("smoke", ["domain=maze", "rl.bayes_decay=0.8"])
    stamp = lambda c, method: stage.settings_fingerprint(c, "T", method, 0)
    assert stamp(cfg, "mprrl_bayes_w") != stamp(other, "mprrl_bayes_w")
    assert stamp(cfg, "mprrl_adaptive") == stamp(other, "mprrl_adaptive")
    assert stamp(cfg, "mprrl_oracle_w") != stamp(cfg, "mprrl_adaptive")
    code = lambda method: {Path(f).name for f in stage.run_settings(cfg, "T", method, 0)[1]}
    assert {"domain.py", "expert.py", "weights.py"} <= code("mprrl_oracle_w")
    assert {"domain.py", "expert.py", "weights.py"} <= code("mprrl_adaptive") and "domain.py" in code("mprrl_evidence_w")
    assert "domain.py" not in code("spirl") and "weights.py" in code("spirl")
    net = config.load("smoke", ["domain=maze", "rl.evidence_discount=0.9"])
    assert stamp(cfg, "mprrl_evidence_w") != stamp(net, "mprrl_evidence_w")
    assert stamp(cfg, "mprrl_adaptive") == stamp(net, "mprrl_adaptive") == stamp(other, "mprrl_adaptive")


# Digests of the maze's smoke runs (case T, seed 0) on the code before w_oracle_agreement was added (integ at
# 0ce3c68, measured on a `git archive` copy of it on the same smoke chain, this machine's CPU, the pinned numerics).
# The _wps row's progress.csv has since changed on purpose (its regulariser is KL(pi || pi*), 55d47d9): with the
# oracle's one-hot weights that is the same objective, so its evaluations keep their bytes and its floor c is ~0.
MAZE_DIGESTS = {"mprrl_adaptive": {"progress.csv": "861c6f878e076e2ee57a0da2b4db5805ef38ea8d75b3586fbf66d350eab80bed",
                                   "eval.csv": "3acc749da03eb93f13127fb7a6e9f848941af70399061f8f50376c865f26bd25"},
                "mprrl_oracle_w_wps": {"progress.csv": None,
                                       "eval.csv": "3acc749da03eb93f13127fb7a6e9f848941af70399061f8f50376c865f26bd25"}}


def without_column(csv_text, name):
    """The CSV's text with one column cut out, every other field's characters untouched."""
    rows = [line.split(",") for line in csv_text.splitlines()]
    i = rows[0].index(name)
    return "".join(",".join(r[:i] + r[i + 1:]) + "\n" for r in rows)


@pytest.mark.parametrize("method", list(MAZE_DIGESTS))
def test_the_maze_rows_gain_the_oracle_agreement_column_and_keep_every_other_byte(maze_smoke_chain, tmp_path, method):
    """On the maze (it has oracle_weights) a per-task row's progress.csv has w_oracle_agreement, the weights' mass on
    the oracle's prior at the skills' starts; cut out, the table is the one of the code before it, byte for
    byte, and so is eval.csv: the oracle is only read (G7's diagnostic), never acted or trained on."""
    art = isolated_artifacts(maze_smoke_chain.upto(3), tmp_path, maze_allowed(method))
    stage04(art, "--case", "T", "--method", method, "--seed", "0", overrides=["domain=maze"])
    run = art / "rl" / "T" / method / "seed0"
    progress = (run / "progress.csv").read_text()
    digest = lambda text: hashlib.sha256(text.encode()).hexdigest()
    if MAZE_DIGESTS[method]["progress.csv"] is None:
        assert (pd.read_csv(run / "progress.csv")["floor"].dropna() < 1e-6).all()  # one-hot w: c = 0
    else:
        assert digest(without_column(progress, "w_oracle_agreement")) == MAZE_DIGESTS[method]["progress.csv"]
    assert digest((run / "eval.csv").read_text()) == MAZE_DIGESTS[method]["eval.csv"]
    agreement = pd.read_csv(run / "progress.csv")["w_oracle_agreement"]
    assert agreement.between(0, 1).all() and (agreement == 1.0).all() == (method == "mprrl_oracle_w_wps")


def test_a_missing_diagnostic_input_is_logged_as_missing_and_the_run_acts_the_same(method_runs, smoke_chain,
                                                                                   tmp_path):
    """Without stage 03b's yaw table, which feeds only w_oracle_agreement, a per-task method still runs: it says
    so, logs the diagnostic as missing (NaN) and its every other number equals the run with the table."""
    method = "mprrl_adaptive"
    art = isolated_artifacts(smoke_chain.upto(3.5), tmp_path, [f for f in ALLOWED[method] if f != YAW_TABLE])
    proc = stage04(art, "--case", CASE, "--method", method, "--seed", "0")
    assert "w_oracle_agreement is logged as missing" in proc.stdout, proc.stdout[-2000:]
    without, with_table = (pd.read_csv(d / "progress.csv") for d in (art / "rl" / CASE / method / "seed0",
                                                                     method_runs[method]))
    assert without["w_oracle_agreement"].isna().all() and with_table["w_oracle_agreement"].notna().any()
    pd.testing.assert_frame_equal(without.drop(columns="w_oracle_agreement"),
                                  with_table.drop(columns="w_oracle_agreement"))
    assert (art / "rl" / CASE / method / "seed0" / "eval.csv").read_bytes() == \
        (method_runs[method] / "eval.csv").read_bytes()
