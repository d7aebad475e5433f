"""mprrl/learners/stats.py against references that are not rliable: scipy's trim_mean and hand-computed IQMs,
a double loop for P(X > Y), a hand-written bootstrap for the intervals; plus seeding and small n."""
import math

import numpy as np
import pytest
from scipy.stats import trim_mean

from mprrl.learners.stats import (decides, improvement_table, iqm_table, iqm_with_ci, probability_of_improvement,
                            verdict)

REPS = 300
POINT = 20  # repetitions where a test checks only the point estimate (the bootstrap still runs)


def poi_double_loop(x, y):
    """P(X > Y) per task by counting every pair (ties 1/2), averaged over tasks."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    x, y = (x[:, None], y[:, None]) if x.ndim == 1 else (x, y)
    per_task = []
    for t in range(x.shape[1]):
        wins = 0.0
        for xi in x[:, t]:
            for yj in y[:, t]:
                wins += 1.0 if xi > yj else 0.5 if xi == yj else 0.0
        per_task.append(wins / (x.shape[0] * y.shape[0]))
    return float(np.mean(per_task))


def percentile_bootstrap(stat, samples, reps, rng):
    """95% percentile CI of stat over resamples of each sample's rows (runs), drawn independently."""
    values = [stat(*(s[rng.integers(0, len(s), len(s))] for s in samples)) for _ in range(reps)]
    return np.percentile(values, [2.5, 97.5])


# ---------- IQM ----------

@pytest.mark.parametrize("n", [4, 5, 7, 8, 10, 13, 20, 64])
def test_iqm_is_scipy_trim_mean(n):
    x = np.random.default_rng(n).normal(size=n) ** 3  # skewed, so trimming matters
    assert iqm_with_ci(x, POINT, 0)[0] == pytest.approx(trim_mean(x, 0.25))
    m = np.random.default_rng(n + 100).normal(size=(n, 3))
    assert iqm_with_ci(m, POINT, 0)[0] == pytest.approx(trim_mean(m, 0.25, axis=None))


@pytest.mark.parametrize("x, iqm", [
    ([10, 1, 7, 3, 5, 2, 8, 4], (3 + 4 + 5 + 7) / 4),           # n = 8: drop 2 each end, keep the middle 4
    ([0, 100, 1, 30, 2, 20, 3, 6, 4, 5], (2 + 3 + 4 + 5 + 6 + 20) / 6),  # n = 10: drop floor(2.5) = 2, keep 6
    ([1, 2, 3, 4, 100], (2 + 3 + 4) / 3),                      # n = 5: drop 1 each end
    ([1, 2, 30], 11.0),                                        # n = 3: floor(0.75) = 0, the plain mean
])
def test_iqm_hand_computed(x, iqm):
    assert iqm_with_ci(x, POINT, 0)[0] == pytest.approx(iqm)


def test_iqm_floor_trim_is_not_the_fractional_middle_half():
    x = [0, 1, 2, 3, 4, 5, 6, 20, 30, 100]  # n = 10
    fractional = (0.5 * 2 + 3 + 4 + 5 + 6 + 0.5 * 20) / 5  # the exact middle 50%: 5.8
    assert iqm_with_ci(x, POINT, 0)[0] == pytest.approx(40 / 6) != pytest.approx(fractional)


def test_iqm_of_runs_by_tasks_flattens():
    m = np.array([[1, 100], [2, 3], [4, 50], [5, 6]])  # 4 runs x 2 tasks
    # all 8 values sorted: 1 2 | 3 4 5 6 | 50 100 (the mean of per-task IQMs would be (3 + 28) / 2)
    assert iqm_with_ci(m, POINT, 0)[0] == pytest.approx(4.5)


# ---------- probability of improvement ----------

@pytest.mark.parametrize("nx, ny", [(5, 5), (6, 9), (10, 3)])
def test_poi_is_the_pair_count_with_half_ties(nx, ny):
    rng = np.random.default_rng(nx * 10 + ny)
    x, y = rng.integers(0, 4, nx) / 4, rng.integers(0, 4, ny) / 4  # few levels: many ties
    p, _, _ = probability_of_improvement(x, y, POINT, 0)
    assert p == pytest.approx(poi_double_loop(x, y))
    assert p + probability_of_improvement(y, x, POINT, 0)[0] == pytest.approx(1.0)


def test_poi_hand_computed_and_tasks():
    # x = [1, 2, 3] vs y = [2, 2]: pairs won 0, 0.5+0.5, 1+1 -> 3 of 6
    assert probability_of_improvement([1, 2, 3], [2, 2], POINT, 0)[0] == pytest.approx(0.5)
    assert probability_of_improvement([3, 4], [1, 2, 3], POINT, 0)[0] == pytest.approx(5.5 / 6)
    x = np.array([[1, 0], [2, 5], [3, 5]])
    y = np.array([[0, 5], [4, 5]])
    assert probability_of_improvement(x, y, POINT, 0)[0] == pytest.approx(poi_double_loop(x, y))
    assert probability_of_improvement(x, x, POINT, 0)[0] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        probability_of_improvement(x, y[:, :1], POINT, 0)


# ---------- the intervals ----------

def test_ci_brackets_and_matches_a_hand_written_bootstrap():
    rng = np.random.default_rng(1)
    x, y = rng.normal(0.6, 0.2, 20), rng.normal(0.4, 0.2, 15)
    iqm, lo, hi = iqm_with_ci(x, 2000, 0)
    assert lo < iqm < hi
    ref_lo, ref_hi = percentile_bootstrap(lambda s: trim_mean(s, 0.25), [x], 2000, np.random.default_rng(7))
    assert abs(lo - ref_lo) < 0.15 * (hi - lo) and abs(hi - ref_hi) < 0.15 * (hi - lo)

    p, lo, hi = probability_of_improvement(x, y, 1000, 0)
    assert lo < p < hi and 0 <= lo and hi <= 1
    pairs = lambda a, b: np.mean((a[:, None] > b[None]) + 0.5 * (a[:, None] == b[None]))
    ref_lo, ref_hi = percentile_bootstrap(pairs, [x, y], 1000, np.random.default_rng(7))
    assert abs(lo - ref_lo) < 0.2 * (hi - lo) and abs(hi - ref_hi) < 0.2 * (hi - lo)


def test_ci_shrinks_with_more_runs():
    rng = np.random.default_rng(2)
    small, large = rng.normal(size=5), rng.normal(size=200)
    w_small = np.subtract(*iqm_with_ci(small, REPS, 0)[2:0:-1])
    w_large = np.subtract(*iqm_with_ci(large, REPS, 0)[2:0:-1])
    assert 0 < w_large < 0.5 * w_small  # ~sqrt(40) = 6x narrower expected
    p_small = probability_of_improvement(small + 0.5, rng.normal(size=5), REPS, 0)
    p_large = probability_of_improvement(large + 0.5, rng.normal(size=200), REPS, 0)
    assert 0 < p_large[2] - p_large[1] < 0.5 * (p_small[2] - p_small[1])


def test_ci_reproducible_and_leaves_global_rng_alone():
    x, y = np.random.default_rng(3).normal(size=(2, 12))
    np.random.seed(123)
    before = np.random.get_state()
    a = iqm_with_ci(x, REPS, 5), probability_of_improvement(x, y, REPS, 5)
    after = np.random.get_state()
    assert before[0] == after[0] and np.array_equal(before[1], after[1]) and before[2:] == after[2:]
    np.random.seed(456)  # a different global state must not change the result
    b = iqm_with_ci(x, REPS, 5), probability_of_improvement(x, y, REPS, 5)
    c = iqm_with_ci(x, REPS, 6), probability_of_improvement(x, y, REPS, 6)
    assert a == b
    assert c[0][0] == a[0][0] and c[0][1:] != a[0][1:] and c[1][1:] != a[1][1:]  # same point, other bounds


def test_one_run_gives_nan_bounds():
    iqm, lo, hi = iqm_with_ci([0.7], REPS, 0)
    assert iqm == pytest.approx(0.7) and math.isnan(lo) and math.isnan(hi)
    p, lo, hi = probability_of_improvement([0.7], [0.1, 0.9, 0.5], REPS, 0)
    assert p == pytest.approx(2 / 3) and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in probability_of_improvement([0.1, 0.2], [0.3], REPS, 0)[1:])
    with pytest.raises(ValueError):
        iqm_with_ci([0.5, float("nan")], REPS, 0)


# ---------- tables and the reading ----------

def test_tables():
    scores = {"mprrl_adaptive": np.array([0.9, 0.8, 0.95, 0.85]), "sac": np.array([0.1, 0.3, 0.2]),
              "spirl": np.array([0.5]), "bc_sac": np.array([])}
    t = iqm_table(scores, REPS, 0)
    assert list(t.columns) == ["method", "n", "mean", "std", "iqm", "iqm_lo", "iqm_hi"]
    assert list(t.method) == ["mprrl_adaptive", "sac", "spirl"] and list(t.n) == [4, 3, 1]
    row = t.set_index("method").loc["sac"]
    assert row["mean"] == pytest.approx(0.2) and row["std"] == pytest.approx(np.sqrt(2 / 300))  # ddof=0
    assert row["iqm"] == pytest.approx(0.2) and row["iqm_lo"] <= 0.2 <= row["iqm_hi"]
    assert t.set_index("method").loc["mprrl_adaptive", "iqm"] == pytest.approx(0.875)
    assert t.set_index("method").loc["spirl", ["iqm_lo", "iqm_hi"]].isna().all()

    p = improvement_table(scores, "mprrl_adaptive", REPS, 0)
    assert list(p.columns) == ["reference", "other", "p", "p_lo", "p_hi"]
    assert list(p.other) == ["sac", "spirl"] and set(p.reference) == {"mprrl_adaptive"}
    assert list(p.p) == pytest.approx([1.0, 1.0])
    assert p.p_lo.isna().tolist() == [False, True]
    assert improvement_table({**scores, "mprrl_adaptive": []}, "mprrl_adaptive", REPS, 0).empty
    with pytest.raises(KeyError):
        improvement_table(scores, "mprrl_adaptiv", REPS, 0)


def test_decides():
    assert decides(0.6, 0.9, 0.1, 0.5) == "a"
    assert decides(0.1, 0.5, 0.6, 0.9) == "b"
    assert decides(0.1, 0.6, 0.5, 0.9) == "undecided"   # overlap
    assert decides(0.5, 0.9, 0.1, 0.5) == "undecided"   # touching counts as overlap
    assert decides(float("nan"), float("nan"), 0.1, 0.2) == "undecided"
    assert decides(0.55, 0.8, 0.5, 0.5) == "a"          # a probability of improvement excluding 0.5
    assert decides(0.45000000000000007, 0.9, 0.1, 0.45) == "undecided"  # touching up to the bootstrap's float noise


NAN = float("nan")


def test_verdict_rule():
    """better = P's CI excludes 0.5 and the IQM CIs are apart (same side); hint = only P's CI; else undecided."""
    assert verdict(0.6, 0.9, (0.6, 0.8), (0.2, 0.4)) == ("better", "a")
    assert verdict(0.0, 0.2, (0.2, 0.4), (0.6, 0.8)) == ("better", "b")
    assert verdict(0.6, 0.9, (0.3, 0.6), (0.2, 0.4)) == ("hint", "a")        # IQM CIs overlap
    assert verdict(0.6, 0.9, (0.4, 0.6), (0.2, 0.4)) == ("hint", "a")        # IQM CIs touch
    assert verdict(0.6, 0.9, (NAN, NAN), (0.2, 0.4)) == ("hint", "a")        # one seed: no IQM CI
    assert verdict(0.5, 0.9, (0.6, 0.8), (0.2, 0.4)) == ("undecided", None)  # P's CI touches 0.5
    assert verdict(0.3, 0.7, (0.6, 0.8), (0.2, 0.4)) == ("undecided", None)  # P's CI holds 0.5
    assert verdict(NAN, NAN, (0.6, 0.8), (0.2, 0.4)) == ("undecided", None)
    assert verdict(0.6, 0.9, (0.2, 0.4), (0.6, 0.8)) == ("undecided", None)  # P and the IQMs disagree


# The square case of the peg's v3 grid (3 seeds), copied from results/peg/results.csv (IQM CIs, as stored) and
# results/peg/improvement.csv (CI of P(mprrl_adaptive > other)): score -> other -> (P CI, the other's IQM CI)
# and the verdict; mprrl_adaptive's own IQM CIs are ADAPTIVE_IQM_CI.
ADAPTIVE_IQM_CI = {"eval_success": (0.45, 0.65), "eval_auc": (0.44250000000000006, 0.5525)}
SQUARE_PAIRS = {
    "eval_success": {
        "mprrl_hardmax": ((0.0, 0.7777777777777778), (0.5, 0.6999999999999998), ("undecided", None)),
        "mprrl_uniform": ((0.7777777777777778, 1.0), (0.4000000000000001, 0.45), ("hint", "a")),  # touch at 0.45
        "mprrl_adaptive_pp": ((0.0, 0.5555555555555556), (0.6, 0.6999999999999998), ("undecided", None)),
        "spirl": ((0.0, 0.2222222222222222), (0.65, 0.85), ("hint", "b")),                       # touch at 0.65
        "spirl_oracle": ((0.0, 0.0), (0.9499999999999998, 1.0), ("better", "b")),
        "sac": ((1.0, 1.0), (0.15, 0.3), ("better", "a")),
        "bc_sac": ((1.0, 1.0), (0.0, 0.15), ("better", "a")),
    },
    "eval_auc": {
        "mprrl_hardmax": ((0.0, 0.6666666666666666), (0.5, 0.595), ("undecided", None)),
        "mprrl_uniform": ((0.7777777777777778, 1.0), (0.40499999999999997, 0.44250000000000006), ("hint", "a")),
        "mprrl_adaptive_pp": ((0.0, 0.4444444444444444), (0.55, 0.615), ("hint", "b")),
        "spirl": ((0.0, 0.4444444444444444), (0.5275, 0.6125), ("hint", "b")),
        "spirl_oracle": ((0.0, 0.0), (0.9525, 0.9574999999999999), ("better", "b")),
        "sac": ((1.0, 1.0), (0.03, 0.09250000000000001), ("better", "a")),
        "bc_sac": ((1.0, 1.0), (0.04, 0.0825), ("better", "a")),
    },
}


@pytest.mark.parametrize("score,other", [(s, o) for s, pairs in SQUARE_PAIRS.items() for o in pairs])
def test_verdict_on_the_peg_square_pairs(score, other):
    """Where the IQM CIs touch (adaptive over uniform, P = 0.94 [0.78, 1.00]; spirl over adaptive), a hint."""
    (p_lo, p_hi), other_ci, expected = SQUARE_PAIRS[score][other]
    assert verdict(p_lo, p_hi, ADAPTIVE_IQM_CI[score], other_ci) == expected
