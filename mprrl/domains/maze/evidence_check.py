"""Which evidence would give the right weights where the route starts (a development tool: an offline check).

  python -m mprrl.domains.maze.evidence_check artifacts_dir=DIR [--out FILE.csv]

For every finished mprrl_evidence_w(_wps) run under DIR/rl: its training episodes are regenerated from the replay
buffer (each skill's start state and z, decoded and replayed in the target maze with env.step_from, which is exact:
the state is the ball's whole state), then each env transition gets two evidences per prior maze:
  D        the dynamics discriminator's LLR, as the rule computes it (weights.transition_llr)
  exact    the LLR of an ideal per-maze forward model: the prior mazes whose s' from (s, a) is the observed one share
           the probability (domain.next_states replays the transition in each prior maze: privileged, it uses their
           simulators), floored as D's; 0 wherever the prior mazes agree
and two targets from each evidence:
  to_go        evidence-to-go, E_t = LLR_t + gamma_e E_t+1 (the rule's target, rl.evidence_discount)
  first_visit  the LLR summed over the first place ahead where the prior mazes differ: the transitions there (exact
               classes) in the cell of the first one at or after t, within VISIT_STEPS of it
The weights a rule would fit are softmax(target); each is scored against the oracle's prior at the transition's
state (sum_i w_i oracle_i, as G7). Writes per case, method, seed, source, target and maze column that agreement
(--out); prints the means over seeds. The oracle never acts here.
"""
import sys
from pathlib import Path

from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import numpy as np
import pandas as pd
import torch

from mprrl.domains.maze import domain as maze
from mprrl.domains.maze.env import MazeEnv
from mprrl.domains.maze.expert import cell_of
from mprrl.infra import artifacts, layout
from mprrl import config
from mprrl.learners import weights

VISIT_STEPS = 20  # first_visit: how long after its first transition a visit to a differing place lasts (two skills)
METHODS = ("mprrl_evidence_w", "mprrl_evidence_w_wps")


def regenerate(env, vae, data):
    """[(obs [n, 4], act [n, 2], next_obs [n, 4])] per training episode of a replay buffer: each skill's actions
    decoded from its z (open loop) and replayed from its start state; a skill that does not end where the buffer
    says stops the tool (the regeneration must be exact)."""
    episodes, current = [], []
    with torch.no_grad():
        for i in range(len(data["obs"])):
            obs, end, done = data["obs"][i].numpy(), data["next_obs"][i].numpy(), bool(data["done"][i])
            for action in vae.decode(data["z"][i:i + 1])[0].numpy():
                next_obs = env.step_from(obs, action)
                current.append((obs, action, next_obs))
                obs = next_obs
                if done and np.abs(obs - end).max() < maze.SAME_STATE:  # the episode ended inside the skill
                    break
            if np.abs(obs - end).max() >= maze.SAME_STATE:
                raise SystemExit(f"skill {i} of the replay buffer does not end where it was stored: not a maze run "
                                 "with the open-loop decoder, or another env")
            if done:
                episodes.append(tuple(np.array(x) for x in zip(*current)))
                current = []
    return episodes


def exact_llr(consistent, floor):
    """LLR_i = log((1 - floor) p_i + floor / m) + log m with p uniform over the prior mazes consistent with the
    observed s' (bool [n, m]; uniform over all where none is): float64 [n, m]."""
    some = consistent.any(1, keepdims=True)
    p = np.where(some, consistent / np.maximum(consistent.sum(1, keepdims=True), 1), 1.0 / consistent.shape[1])
    return weights.floored_llr(p, floor)


def first_visit(llr, differ, cells):
    """float64 [n, m]: per transition t the LLR summed over the first visit ahead to a place where the prior mazes
    differ: the differing transitions at or after the first one (t* >= t), in t*'s cell, before t* + VISIT_STEPS."""
    out, where = np.zeros_like(llr), np.flatnonzero(differ)
    for t in range(len(llr)):
        ahead = where[where >= t]
        if len(ahead):
            visit = ahead[(ahead < ahead[0] + VISIT_STEPS) & (cells[ahead] == cells[ahead[0]]).all(1)]
            out[t] = llr[visit].sum(0)
    return out


def run_rows(cfg, case, method, run_dir):
    """Rows (source, target, column, states, agreement) of one run."""
    priors = list(cfg.cases[case])
    vae = loading.skill_model(artifacts.require(layout.skills_dir(cfg, case) / layout.SKILL_MODEL))["vae"]
    disc, shapes = loading.discriminator(artifacts.require(layout.discriminator_path(cfg, case, "dynamics")))
    assert shapes == priors, (shapes, priors)
    oracle = maze.oracle_weights(cfg, case)
    env = MazeEnv(case, cfg.env)
    episodes = regenerate(env, vae, loading.checkpoint(run_dir / layout.CHECKPOINT)["buffer"]["data"])
    env.close()
    floor, found = cfg.rl.evidence_llr_floor, []
    for obs, act, next_obs in episodes:
        alike = np.abs(maze.next_states(cfg, priors, obs, act) - next_obs[:, None]).max(-1) < maze.SAME_STATE
        differ = ~(alike.all(1) | ~alike.any(1))  # some prior mazes give the observed s' and some do not
        cells = np.array([cell_of(o[:2], cfg.env) for o in obs])
        right = np.stack([oracle(o) for o in obs])
        for source, llr in (("D", weights.transition_llr(disc, obs, act, next_obs, floor)),
                            ("exact", exact_llr(alike, floor))):
            for target, values in (("to_go", weights.evidence_to_go(llr, cfg.rl.evidence_discount)),
                                   ("first_visit", first_visit(llr, differ, cells))):
                w = torch.softmax(torch.as_tensor(values), -1).numpy()
                found.append(pd.DataFrame(dict(source=source, target=target, column=cells[:, 1],
                                               agreement=(w * right).sum(1))))
    table = pd.concat(found)
    rows = table.groupby(["source", "target", "column"]).agreement.agg(["mean", "size"]).reset_index()
    return rows.rename(columns={"mean": "agreement", "size": "states"})


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--out", default=None, help="csv to write (default: print only)")
    args, cfg = config.from_cli(parser, [*sys.argv[1:], "domain=maze"])  # the maze's runs, whatever the profile
    torch.set_num_threads(1)
    tables = []
    for run_dir in sorted((Path(cfg.artifacts_dir) / "rl").glob("*/*/seed*")):
        case, method = run_dir.parts[-3:-1]
        if method in METHODS and (run_dir / "summary.json").exists():
            rows = run_rows(cfg, case, method, run_dir)
            tables.append(rows.assign(case=case, method=method, seed=int(run_dir.name.removeprefix("seed"))))
            print(f"{case}/{method}/{run_dir.name}: read", flush=True)
    if not tables:
        raise SystemExit(f"no finished run of {' or '.join(METHODS)} under {Path(cfg.artifacts_dir) / 'rl'}")
    table = pd.concat(tables)[["case", "method", "seed", "source", "target", "column", "states", "agreement"]]
    start = table[table.column == cfg.env.start_column].groupby(["case", "source", "target"]).agreement.mean()
    everywhere = table.groupby(["case", "source", "target"]).apply(
        lambda r: (r.agreement * r.states).sum() / r.states.sum(), include_groups=False)
    print(pd.DataFrame({"start column": start, "every state": everywhere}).round(3).to_string())
    if args.out:
        artifacts.save_csv(Path(args.out), table)


if __name__ == "__main__":
    main()
