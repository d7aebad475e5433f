"""The family card (stage 03b): every prior source alone on every target, on fixed seeds shared by every
source; the uniform product prior's actor against a hand-computed product; reachable fits at +-90 deg."""
import importlib
import math

import numpy as np
import pandas as pd
import pytest
import torch

from mprrl import domains
from mprrl.domains.peg.expert import nearest_symmetric_yaw
from mprrl.infra import artifacts
from mprrl import config
from mprrl.learners import nets, rollout

CFG = config.load("smoke")
gates_stage = importlib.import_module("03b_check_gates")  # tests/conftest.py puts the repo root on sys.path


def test_the_card_covers_every_target_and_source_on_shared_seeds(smoke_chain, monkeypatch):
    art = smoke_chain.upto(2)
    cfg = config.load("smoke", [f"artifacts_dir={art}"])
    calls = []

    def recording(env, act, seeds):
        calls.append((env.shape, list(seeds)))
        return 0.5
    monkeypatch.setattr(rollout, "success_rate", recording)
    seeds = artifacts.eval_reset_seeds(cfg.seed, 3)
    card = gates_stage.family_card(cfg, domains.get("peg"), seeds)
    targets = config.model_cases(cfg)
    assert set(card.target) == set(domains.get("peg").TASKS) == set(targets)
    for target, prior_tasks in targets.items():
        assert list(card[card.target == target].source) == [*prior_tasks, "pooled", "product", "own"]
    assert len(calls) == len(card) and {tuple(s) for _, s in calls} == {tuple(seeds)}  # one seed list for all
    assert [shape for shape, _ in calls] == list(card.target)  # each source ran in its target's env


def test_card_grid_puts_the_own_prior_on_the_diagonal_and_judges_transfer():
    card = pd.DataFrame([("square", s, v) for s, v in [("circle", 0.1), ("hexagon", 0.3), ("triangle", 0.7),
                                                       ("pooled", 0.2), ("product", 0.4), ("own", 0.8)]]
                        + [("circle", s, 0.5) for s in ["hexagon", "square", "triangle", "pooled", "product"]]
                        + [("circle", "own", 0.6)], columns=["target", "source", "success"])
    cfg = config.load("smoke", ["card_cases={circle: [hexagon, square, triangle]}"])
    grid = gates_stage.card_grid(cfg, card)
    assert list(grid.columns) == ["circle", "hexagon", "square", "triangle", "pooled", "product"]
    assert grid.loc["square", "square"] == 0.8 and grid.loc["circle", "circle"] == 0.6
    assert grid.loc["square", "triangle"] == 0.7
    verdicts = gates_stage.transfer_verdicts(cfg, card)
    assert verdicts["square"] == ("triangle", 0.7, 0.8, False)  # 0.7 >= 0.8 x 0.8: no transfer needed
    assert verdicts["circle"][3] is False                     # 0.5 >= 0.8 x 0.6
    card.loc[(card.target == "square") & (card.source == "triangle"), "success"] = 0.6
    assert gates_stage.transfer_verdicts(cfg, card)["square"] == ("triangle", 0.6, 0.8, True)  # 0.6 < 0.64


def test_product_actor_decodes_the_precision_weighted_mean():
    torch.manual_seed(0)
    vae = nets.SkillVAE(4, 3, 2, [16])
    priors = {name: nets.GaussianMLP(5, 2, [8]) for name in ("a", "b")}
    model = {"vae": vae, "priors": priors}
    obs = torch.randn(5)
    (m1, s1), (m2, s2) = (p(obs[None]) for p in priors.values())
    v1, v2 = (2 * s1).exp(), (2 * s2).exp()
    mean = (m1 / v1 + m2 / v2) / (1 / v1 + 1 / v2)  # equal weights: the 1/2s cancel in the mean
    expected = vae.decode(mean)[0].detach().numpy()
    act = rollout.product_actor(model, ["a", "b"])
    got = np.stack([act(obs.numpy(), k) for k in range(act.horizon)])  # open loop: the k-th decoded at k = 0
    assert act.horizon == 4 and torch.allclose(torch.as_tensor(got), torch.as_tensor(expected), atol=1e-6)
    same = rollout.product_actor({"vae": vae, "priors": {"a": priors["a"], "b": priors["a"]}}, ["a", "b"])
    alone = rollout.prior_actor(model, "a")
    assert torch.allclose(torch.as_tensor(same(obs.numpy(), 0)), torch.as_tensor(alone(obs.numpy(), 0)), atol=1e-6)


def test_card_cases_must_not_repeat_a_case():
    with pytest.raises(config.ConfigError, match="already a case"):
        config.load("smoke", ["card_cases={hexagon: [circle, square, triangle]}"])
    assert config.load("v2").card_cases == {} and config.load("smoke", ["domain=maze"]).card_cases == {}


def test_fits_beyond_the_setpoints_reach_are_not_chosen():
    third = 2 * math.pi / 3
    assert nearest_symmetric_yaw(1.4, "triangle") == pytest.approx(third)       # unbounded: 120 deg
    assert nearest_symmetric_yaw(1.4, "triangle", 1.75) == 0                    # 120 deg > 1.75 rad
    assert nearest_symmetric_yaw(-1.4, "triangle", 1.75) == 0
    assert nearest_symmetric_yaw(1.5, "square", 1.75) == pytest.approx(math.pi / 2)
    assert nearest_symmetric_yaw(1.6, "hexagon", 1.75) == pytest.approx(math.pi / 3)  # 120 out, 60 in
    assert nearest_symmetric_yaw(0.9, "hexagon", 1.75) == pytest.approx(math.pi / 3)  # within reach: unchanged
    assert nearest_symmetric_yaw(1.6, "circle", 1.75) == 1.6
