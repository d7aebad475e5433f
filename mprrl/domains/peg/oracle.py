"""The peg's privileged oracle weights (mprrl_oracle_w): the best single prior per bin of the peg's raw yaw.

The shapes differ in their holes' symmetry, so which prior's skills insert on a target depends on the yaw the
peg starts at (results/peg/README.md, "Which single prior fits at which yaw"). Stage 03b measures it (`measure`):
each prior of a case alone (its mean skill, rollout.prior_actor) on the target, on the first
gates.yaw_oracle_episodes evaluation reset seeds, per bin of BIN_DEG degrees of the episode's initial RAW yaw
offset (obs[YAW_OFFSET], peg to hole, not folded by the target's symmetry: a prior turns the peg to ITS shape's
nearest fit, so which prior fits depends on the raw angle, not on the misalignment to the target). A bin's best
prior has the highest success there; "" where none succeeds. The table is saved with its digest as
<artifacts_dir>/gates/<case>/yaw_oracle.csv, and stage 04 reads it (domain.oracle_inputs).

The weights (`oracle_weights`): one-hot on the best prior of the bin of the CURRENT raw yaw (the oracle rule asks
at the episode's start and at each skill's start), uniform where that bin has no best prior or lies outside the
measured +-90 degrees. A prior that turns the peg moves it across bins, towards a fit where the best prior turns
no further: the rule is a function of the state, as the maze's region switch is.
"""
from pathlib import Path

import numpy as np
import pandas as pd

from mprrl.domains.peg.env import YAW_OFFSET
from mprrl.infra import artifacts
from mprrl.learners import rollout

BIN_DEG = 15  # bin width: +-90 deg in 12 bins, ~20 episodes a bin at 240 episodes
BIN_EDGES_DEG = np.arange(-90, 90 + BIN_DEG, BIN_DEG)  # the range of env.init_yaw_range (+-90 deg)


def table_path(cfg, case):
    """The case's table of success per prior and yaw bin (stage 03b)."""
    return Path(cfg.artifacts_dir) / "gates" / case / "yaw_oracle.csv"


def episodes(env, act, reset_seeds):
    """float [n, 2]: (initial raw yaw offset in degrees, success) of act on each reset seed."""
    out = []
    for seed in reset_seeds:
        yaw = float(np.degrees(env.reset(seed=seed)[0][YAW_OFFSET]))
        out.append((yaw, rollout.episode(env, act, seed)["success"]))
    return np.array(out, dtype=float)


def yaw_table(case, env, actors, reset_seeds):
    """DataFrame (case, yaw_lo_deg, yaw_hi_deg, source, episodes, success, best) of each actor {source: act} on the
    target env, per yaw bin; best: the bin's best source but "own" (the target's own prior, if it is measured)."""
    rows = []
    for source, act in actors.items():
        found = episodes(env, act, reset_seeds)
        for lo, hi in zip(BIN_EDGES_DEG[:-1], BIN_EDGES_DEG[1:]):
            mask = (found[:, 0] >= lo) & (found[:, 0] < hi)
            rows.append(dict(case=case, yaw_lo_deg=int(lo), yaw_hi_deg=int(hi), source=source, episodes=int(mask.sum()),
                             success=float(found[mask, 1].mean()) if mask.any() else np.nan))
        print(f"yaw oracle, {case}: {source} alone, success {found[:, 1].mean():.2f} over {len(found)} episodes",
              flush=True)
    table = pd.DataFrame(rows)
    best = {}  # per bin the best prior; "" where none succeeds (or no episode started there)
    for lo, r in table[table.source != "own"].dropna(subset=["success"]).groupby("yaw_lo_deg"):
        best[lo] = r.source[r.success.idxmax()] if r.success.max() > 0 else ""
    table["best"] = table.yaw_lo_deg.map(best).fillna("")
    return table


def best_by_bin(table):
    """{bin's lower edge in degrees: its best prior, or ""} of a yaw table."""
    best = table.drop_duplicates("yaw_lo_deg").set_index("yaw_lo_deg")["best"]
    return {int(lo): "" if pd.isna(b) else str(b) for lo, b in best.items()}


def weights_of_yaw(best, priors):
    """obs -> float32 [m]: one-hot on best[bin of obs's raw yaw] among priors, uniform where it is "" or missing."""
    m = len(priors)

    def weights_of(obs):
        lo = int(BIN_DEG * np.floor(np.degrees(float(obs[YAW_OFFSET])) / BIN_DEG))
        source = best.get(lo, "")
        return np.eye(m, dtype=np.float32)[priors.index(source)] if source else np.full(m, 1 / m, np.float32)

    return weights_of


def oracle_weights(cfg, case):
    """The privileged weights of mprrl_oracle_w from the case's stage-03b table (a missing or corrupt one stops the
    stage, naming 03b)."""
    path, priors = table_path(cfg, case), list(cfg.cases[case])
    best = best_by_bin(artifacts.read_csv(path, "03b_check_gates.py (make gates)"))
    if set(best.values()) - {"", *priors}:
        artifacts.fail(f"{path} names priors {sorted(set(best.values()) - {'', *priors})} that case {case} does not "
                       f"have ({', '.join(priors)}): it was made for other cases; rerun 03b_check_gates.py (make gates)")
    return weights_of_yaw(best, priors)


def composed_success(table):
    """The episode-weighted success of the bins' best priors (0 where a bin has none): the per-yaw composition's,
    measured on the same episodes that picked it (so an upper estimate)."""
    name = table.best.fillna("")  # read back from the CSV, "" is NaN
    best = table[(table.source == name) & (name != "")]
    return float((best.success * best.episodes).sum() / table.drop_duplicates("yaw_lo_deg").episodes.sum())


def measure(cfg, case, case_model, env):
    """Stage 03b: the case's yaw table (its priors alone on the target), saved with its digest; returns it and its
    gate row: the per-yaw composition beats the best single prior over the same episodes, else no per-yaw rule
    makes sense on this target."""
    reset_seeds = artifacts.eval_reset_seeds(cfg.seed, cfg.gates.yaw_oracle_episodes)
    actors = {task: rollout.prior_actor(case_model, task) for task in cfg.cases[case]}
    table = yaw_table(case, env, actors, reset_seeds)
    artifacts.save_csv(table_path(cfg, case), table, checked=True)
    overall = {s: float((r.success.fillna(0) * r.episodes).sum() / r.episodes.sum())
               for s, r in table.groupby("source", sort=False)}
    single = max(overall, key=overall.get)
    composed = composed_success(table)
    row = dict(gate="yaw oracle: best prior per yaw bin", case=case, task=case, value=composed,
               source=f"composed by {BIN_DEG}-deg bin vs best single, {single} ({len(reset_seeds)} episodes)",
               threshold=f"> {overall[single]:.2f}", holds=bool(composed > overall[single]))
    return table, row
