"""bench/peer_sb3.py: SB3's SAC on the registered env for a few hundred steps, in stage 04's table
format, evaluated on the kit's evaluation reset seeds. Needs the bench requirements (make bench runs
this file after installing them); skipped without stable-baselines3."""
import importlib.util
import json

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from mprrl.infra import artifacts

from mprrl import config
from mprrl.domains.peg.env import ENV_ID
from conftest import ROOT, run_stage

sb3 = pytest.importorskip("stable_baselines3")

SCRIPT = "bench/peer_sb3.py"
CASE = "hexagon"
CFG = config.load("smoke")


def load_peer_script():
    spec = importlib.util.spec_from_file_location("peer_sb3", ROOT / SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_peer_script_on_tiny_settings(tmp_path):
    # smoke profile: 3 episodes of 80 steps (240 steps, SB3 learns after its 100 random ones), 2 evaluations
    args = ["--profile", "smoke", f"artifacts_dir={tmp_path}", "--case", CASE, "--seed", "0"]
    run_stage(SCRIPT, *args)
    run = tmp_path / "peer" / CASE / "sb3_sac" / "seed0"
    progress, evals = pd.read_csv(run / "progress.csv"), pd.read_csv(run / "eval.csv")
    summary = json.loads((run / "summary.json").read_text())
    # stage 04's columns and rows
    priors = CFG.cases[CASE]
    assert list(progress.columns) == ["episode", "env_steps", "return", "success", "insertion_depth"] + \
        [f"w_{s}" for s in priors] + ["alpha", "kl"]
    assert progress["episode"].tolist() == list(range(CFG.rl.episodes)) == list(range(summary["episodes"]))
    steps = np.diff(np.concatenate([[0], progress["env_steps"]]))
    assert ((steps >= 1) & (steps <= CFG.env.episode_steps)).all()
    assert set(progress["success"]) <= {0, 1} and (progress["alpha"] > 0).all()
    assert progress[[f"w_{s}" for s in priors] + ["kl"]].isna().all().all()
    # evaluations where stage 04 makes them: after every eval_period episodes and after the last
    r = CFG.rl
    assert evals["episode"].tolist() == [e for e in range(r.episodes)
                                         if (e + 1) % r.eval_period == 0 or e + 1 == r.episodes]
    assert list(evals.columns) == ["episode", "env_steps", "eval_success_rate", "eval_return"]
    assert summary["sb3_hyperparameters"]["learning_starts"] == "100"  # SB3's defaults, not the kit's
    # the saved final model, re-evaluated here on the kit's evaluation seeds, gives the last eval row
    model = sb3.SAC.load(run / "model.zip")
    env = gym.make(ENV_ID, shape=CASE, scaled_obs=True, max_episode_steps=CFG.env.episode_steps, **CFG.env)
    returns = []
    for reset_seed in artifacts.eval_reset_seeds(CFG.seed, r.eval_episodes):
        obs, _ = env.reset(seed=reset_seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    env.close()
    assert evals["eval_return"].iloc[-1] == pytest.approx(np.mean(returns), rel=1e-9)
    # a complete run with the same settings is skipped
    assert "up to date; skipped" in run_stage(SCRIPT, *args).stdout


def test_training_episodes_start_from_the_kits_reset_seeds():
    peer = load_peer_script()
    env = peer.KitResets(peer.make_env(CFG, CASE), CFG.seed, 1)
    plain = peer.make_env(CFG, CASE)
    for e in range(2):
        obs, _ = env.reset(seed=123)  # SB3's seed is ignored: episode e has the kit's reset seed
        expected, _ = plain.reset(seed=artifacts.derive_seed(CFG.seed, 1, e))
        np.testing.assert_array_equal(obs, expected)
    env.close()
    plain.close()
