"""Uncertainty of a results table across seeds, after Agarwal et al. 2021 ("Deep RL at the edge of
the statistical precipice"), computed with rliable 1.2.0.

A method's scores are [runs, tasks] (a 1-d array is one task): one run per seed, and here a task is
one transfer case (target), so a table per case has one task. With a handful of seeds a mean +- std
hides how little the seeds pin down, so each method gets its interquartile mean (IQM, robust to one
outlier seed) with a 95% stratified-bootstrap CI, and pairs of methods get the probability of
improvement P(X > Y) with its CI.

What rliable 1.2.0 does, checked in its source (and in tests/test_stats.py against references):
- IQM is scipy.stats.trim_mean(scores, 0.25, axis=None): the [runs, tasks] matrix is flattened and
  floor(N/4) values are cut from each end, no fractional weights; so for N not divisible by 4 it
  averages more than the middle half (N = 10: the middle 6), and for N < 4 it is the plain mean.
- Its bootstrap draws with numpy's *global* RNG (np.random.choice in StratifiedBootstrap's
  update_indices); the `random_state` argument is handed to arch, which only warns that it is
  deprecated, and is never used for the resampling. So we seed the global RNG around each call and
  restore its state afterwards.
- arch 7.2.0 does not import under pandas 3 (pandas' private deprecate_kwarg gained a leading
  warning-class argument); see _import_rliable.
"""
import contextlib
import sys

import numpy as np
import pandas as pd

CI_SIZE = 0.95  # coverage of every interval here (rliable's default)


def _import_rliable():
    """Import rliable; if arch 7.2.0 breaks on pandas 3's deprecate_kwarg, retry with the old call form.

    arch.univariate (imported by arch/__init__, hence by rliable) decorates with pandas' private
    deprecate_kwarg(old, new), which pandas 3 changed to deprecate_kwarg(klass, old, new). During
    the retry only, a call whose first argument is a name gets klass=FutureWarning prepended; the
    pandas function is restored at once. It touches arch's GARCH plotting, nothing we use.
    """
    try:
        from rliable import library, metrics
        return library, metrics
    except TypeError as err:
        if "deprecate_kwarg" not in str(err):
            raise
    for name in [m for m in sys.modules if m.split(".")[0] in ("arch", "rliable")]:
        del sys.modules[name]  # the half-imported packages of the failed attempt
    import pandas.util._decorators as pd_decorators
    new_style = pd_decorators.deprecate_kwarg

    def old_style(*args, **kwargs):
        if args and isinstance(args[0], str):
            args = (FutureWarning, *args)
        return new_style(*args, **kwargs)

    pd_decorators.deprecate_kwarg = old_style
    try:
        from rliable import library, metrics
    finally:
        pd_decorators.deprecate_kwarg = new_style
    return library, metrics


rly, metrics = _import_rliable()


@contextlib.contextmanager
def _seeded_global_rng(seed):
    """Seed numpy's global RNG (the one rliable 1.2.0 resamples with) and put its state back after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _runs_by_tasks(scores):
    """A 1-d vector of per-run scores -> [runs, 1]; [runs, tasks] as is. Non-finite scores are refused:
    np.partition sorts a NaN last, so the IQM would silently trim or average it."""
    s = np.asarray(scores, dtype=float)
    s = s[:, None] if s.ndim == 1 else s
    if s.ndim != 2 or s.size == 0:
        raise ValueError(f"scores must be a non-empty [runs] or [runs, tasks] array, got shape {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError("scores contain NaN or inf")
    return s


def _iqm(s):
    return np.array([metrics.aggregate_iqm(s)])


def _poi(x, y):
    return np.array([metrics.probability_of_improvement(x, y)])


def iqm_with_ci(scores, reps, seed):
    """(IQM, lo, hi): the interquartile mean of the runs and its 95% stratified-bootstrap CI.

    The bootstrap resamples runs within each task (rliable's StratifiedBootstrap, percentile method)
    with `reps` repetitions; the result depends only on `seed`, not on numpy's global RNG, which is
    left as found. With fewer than 2 runs the CI is undefined: lo = hi = NaN (rliable would return
    the degenerate [IQM, IQM]).
    """
    s = _runs_by_tasks(scores)
    iqm = float(_iqm(s)[0])
    if s.shape[0] < 2:
        return iqm, float("nan"), float("nan")
    with _seeded_global_rng(seed):
        _, ci = rly.get_interval_estimates({"m": s}, _iqm, reps=reps, confidence_interval_size=CI_SIZE)
    lo, hi = ci["m"][:, 0]
    return iqm, float(lo), float(hi)


def probability_of_improvement(x, y, reps, seed):
    """(p, lo, hi): P(X > Y), a random run of method x beating one of method y, ties counting 1/2
    (averaged over tasks), with its 95% bootstrap CI (x's and y's runs resampled independently).

    p = 0.5 means no difference; a CI excluding 0.5 says which method tends to win. Seeded as
    iqm_with_ci. With fewer than 2 runs on either side the CI is undefined: lo = hi = NaN.
    """
    sx, sy = _runs_by_tasks(x), _runs_by_tasks(y)
    if sx.shape[1] != sy.shape[1]:
        raise ValueError(f"x and y have different numbers of tasks: {sx.shape[1]} vs {sy.shape[1]}")
    p = float(_poi(sx, sy)[0])
    if min(sx.shape[0], sy.shape[0]) < 2:
        return p, float("nan"), float("nan")
    with _seeded_global_rng(seed):
        _, ci = rly.get_interval_estimates({"p": [sx, sy]}, _poi, reps=reps, confidence_interval_size=CI_SIZE)
    lo, hi = ci["p"][:, 0]
    return p, float(lo), float(hi)


def iqm_table(scores_by_method, reps, seed):
    """{method: per-seed scores} -> DataFrame(method, n, mean, std, iqm, iqm_lo, iqm_hi), one row a method.

    std is the population std (ddof=0) over runs, as the curves' bands; iqm_lo/iqm_hi are NaN when
    n < 2. A method with no runs is skipped. Every method is bootstrapped with the same seed, so a
    row does not change when methods are added to or removed from the table.
    """
    rows = []
    for method, scores in scores_by_method.items():
        if np.size(scores) == 0:
            continue
        s = _runs_by_tasks(scores)
        iqm, lo, hi = iqm_with_ci(s, reps, seed)
        rows.append(dict(method=method, n=s.shape[0], mean=float(s.mean()), std=float(s.std(ddof=0)),
                         iqm=iqm, iqm_lo=lo, iqm_hi=hi))
    return pd.DataFrame(rows, columns=["method", "n", "mean", "std", "iqm", "iqm_lo", "iqm_hi"])


def improvement_table(scores_by_method, reference, reps, seed):
    """DataFrame(reference, other, p, p_lo, p_hi): P(reference > other) for every other method.

    Methods with no runs are skipped (no rows at all if the reference has none); p_lo/p_hi are NaN
    when either side has fewer than 2 runs. A reference missing from the dict is a KeyError, as a
    misspelt name should be.
    """
    ref = scores_by_method[reference]
    rows = []
    if np.size(ref) > 0:
        for other, scores in scores_by_method.items():
            if other == reference or np.size(scores) == 0:
                continue
            p, lo, hi = probability_of_improvement(ref, scores, reps, seed)
            rows.append(dict(reference=reference, other=other, p=p, p_lo=lo, p_hi=hi))
    return pd.DataFrame(rows, columns=["reference", "other", "p", "p_lo", "p_hi"])


# Two CIs count as touching when their facing ends are this close: a bootstrap's bounds are float sums, so
# the same value can come out 1e-16 apart (0.45 and 0.45000000000000007).
TOUCH_TOL = 1e-9


def decides(a_lo, a_hi, b_lo, b_hi):
    """Which interval lies wholly above the other, "a" or "b"; "undecided" if they overlap or touch
    (ends within TOUCH_TOL, or a bound is NaN). For a probability of improvement pass (p_lo, p_hi, 0.5, 0.5)."""
    return "a" if a_lo - b_hi > TOUCH_TOL else "b" if b_lo - a_hi > TOUCH_TOL else "undecided"


# The rule every ordering of two methods a, b in this kit follows (stage 05's improvement table and
# results.md, and the README's readings):
#   "better": the CI of P(a > b) excludes 0.5 AND the two methods' IQM CIs neither overlap nor touch,
#             on the same side (the winner is the side P points to);
#   "hint":   the CI of P(a > b) excludes 0.5, but the IQM CIs overlap or touch (or one is undefined);
#   "undecided": otherwise (the P CI holds or touches 0.5, is undefined, or the IQM CIs are separated
#             the other way round).
def verdict(p_lo, p_hi, a_iqm_ci, b_iqm_ci):
    """(strength, winner) of a against b by the rule above: ("better" | "hint", "a" | "b") or
    ("undecided", None). p_lo, p_hi: the CI of P(a > b); a_iqm_ci, b_iqm_ci: (lo, hi) of each IQM."""
    by_p = decides(p_lo, p_hi, 0.5, 0.5)
    if by_p == "undecided":
        return "undecided", None
    by_iqm = decides(*a_iqm_ci, *b_iqm_ci)
    if by_iqm == "undecided":
        return "hint", by_p
    return ("better", by_p) if by_iqm == by_p else ("undecided", None)
