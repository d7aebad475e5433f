"""The peg's privileged oracle weights (mprrl/domains/peg/oracle.py) against hand-built tables: the bin of the current raw
yaw picks its best prior, one-hot; uniform where the bin has none or lies outside the measured range."""
import numpy as np
import pandas as pd
import pytest

from mprrl.domains.peg import oracle
from mprrl.domains.peg.env import OBS_DIM, YAW_OFFSET
from mprrl.infra import artifacts
from mprrl import config

PRIORS = ["circle", "hexagon", "triangle"]


def obs_at(yaw_deg):
    obs = np.zeros(OBS_DIM, np.float32)
    obs[YAW_OFFSET] = np.radians(yaw_deg)
    return obs


def hand_table(monkeypatch):
    """yaw_table of three priors on hand-made episodes: (yaw, success) per source, in place of the rollouts."""
    found = {"circle": [(-80, 1), (-70, 0), (40, 0), (50, 0)], "hexagon": [(-80, 0), (-70, 0), (40, 1), (50, 1)],
             "triangle": [(-80, 0), (-70, 0), (40, 1), (50, 0)]}
    monkeypatch.setattr(oracle, "episodes", lambda env, act, seeds: np.array(found[act], float))
    return oracle.yaw_table("square", None, {p: p for p in PRIORS}, None)


def test_the_yaw_table_bins_episodes_and_names_each_bins_best(monkeypatch):
    table = hand_table(monkeypatch)
    assert len(table) == 12 * 3 and (table.groupby("source").episodes.sum() == 4).all()
    at = table.set_index(["source", "yaw_lo_deg"])
    assert at.loc[("circle", -90), "success"] == 1.0 and at.loc[("circle", -75), "episodes"] == 1
    assert at.loc[("hexagon", 30), "success"] == 1.0 and at.loc[("triangle", 30), "success"] == 1.0
    assert np.isnan(at.loc[("circle", 0), "success"])  # no episode started there
    best = oracle.best_by_bin(table)
    # -75: nobody succeeds; 30: a tie between hexagon and triangle goes to the first in the case's order
    assert best[-90] == "circle" and best[-75] == "" and best[30] == "hexagon" and best[45] == "hexagon"
    assert best[0] == ""
    # composed: per bin its best prior's success, weighted by the bin's episodes: (1 + 0 + 1 + 1) / 4
    assert oracle.composed_success(table) == pytest.approx(3 / 4)


def test_the_oracle_is_one_hot_on_the_current_bins_best_and_uniform_elsewhere(monkeypatch, tmp_path):
    cfg = config.load("smoke", [f"artifacts_dir={tmp_path}"])
    artifacts.save_csv(oracle.table_path(cfg, "square"), hand_table(monkeypatch), checked=True)
    weights_of = oracle.oracle_weights(cfg, "square")  # read back: "" is NaN in the CSV
    assert list(cfg.cases["square"]) == PRIORS
    one_hot = lambda p: np.eye(3, dtype=np.float32)[PRIORS.index(p)]
    for yaw, expected in [(-85, one_hot("circle")), (-89.9, one_hot("circle")), (31, one_hot("hexagon")),
                          (59.9, one_hot("hexagon")), (-70, np.full(3, 1 / 3)), (5, np.full(3, 1 / 3)),
                          (95, np.full(3, 1 / 3)), (-120, np.full(3, 1 / 3))]:
        w = weights_of(obs_at(yaw))
        assert w.dtype == np.float32 and np.allclose(w, expected), yaw


def test_a_corrupt_yaw_table_stops_the_oracle_naming_stage_03b(monkeypatch, tmp_path):
    cfg = config.load("smoke", [f"artifacts_dir={tmp_path}"])
    path = oracle.table_path(cfg, "square")
    artifacts.save_csv(path, hand_table(monkeypatch), checked=True)
    path.write_text(path.read_text().replace("circle", "cirkle", 1))
    with pytest.raises(SystemExit, match="03b_check_gates.py"):
        oracle.oracle_weights(cfg, "square")


def test_a_yaw_table_of_other_priors_stops_the_oracle_naming_stage_03b(monkeypatch, tmp_path):
    cfg = config.load("smoke", [f"artifacts_dir={tmp_path}"])
    artifacts.save_csv(oracle.table_path(cfg, "hexagon"), hand_table(monkeypatch), checked=True)  # square's priors
    with pytest.raises(SystemExit):
        oracle.oracle_weights(cfg, "hexagon")


def test_g7_weighs_each_bin_by_its_states_and_averages_the_seeds():
    from mprrl.domains.peg.yaw_oracle import g7_table
    rows = pd.DataFrame(dict(case="square", method="m", seed=[0, 0, 0, 1], yaw_lo_deg=[0, 15, 60, 0],
                             states=[30, 10, 5, 10], agreement=[0.8, 0.4, np.nan, 0.2]))
    gate = g7_table(rows, 0.5).set_index(["case", "method"])
    # seed 0: (0.8 * 30 + 0.4 * 10) / 40 = 0.7 (the bin without a best prior left out); seed 1: 0.2
    assert gate.loc[("square", "m"), "agreement"] == pytest.approx(0.45) and gate.loc[("square", "m"), "seeds"] == 2
    assert not gate.loc[("square", "m"), "admitted"]
    assert g7_table(rows.assign(agreement=np.nan), 0.5).empty


def test_g7_over_sittings_keeps_earlier_runs_and_replaces_the_ones_measured_again():
    from mprrl.domains.peg.yaw_oracle import merged
    earlier = pd.DataFrame(dict(case="square", method=["a", "a", "b"], seed=[0, 0, 0], yaw_lo_deg=[0, 15, 0],
                                states=[1, 2, 3], agreement=[0.1, 0.2, 0.3]))
    fresh = pd.DataFrame(dict(case="square", method=["b", "a"], seed=[0, 1], yaw_lo_deg=[0, 0], states=[4, 5],
                              agreement=[0.9, 0.8]))
    rows = merged(earlier, fresh)
    assert list(zip(rows.method, rows.seed, rows.agreement)) == [("a", 0, 0.1), ("a", 0, 0.2), ("a", 1, 0.8),
                                                                 ("b", 0, 0.9)]
    pd.testing.assert_frame_equal(merged(earlier, pd.DataFrame()), earlier)
    pd.testing.assert_frame_equal(merged(pd.DataFrame(), fresh), fresh)
