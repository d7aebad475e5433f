"""Where a shape's own skill prior loses the expert (peg v3, P2): four policies on the same fixed episodes.

For every shape, on the gates' reset seeds (artifacts.eval_reset_seeds, gates.episodes of them):
  expert     the scripted expert as stage 01 runs it (its noise from rng [seed, 1])
  replay     posterior replay: at each skill start, the expert's own next H actions from this state (a
             look-ahead in a saved copy of the simulation, then restored), encoded by the skill VAE and
             decoded from the posterior mean (a closed-loop decoder at each state it meets): what the VAE
             and the decoding cost
  mean       the shape's own prior alone at its mean skill (stage 03b's own-prior gate)
  sample     the same with z sampled from the prior (torch seed = the reset seed)
The skill model of a shape: its oracle if it is a target (config.model_cases), else the first case that has it;
--model NAME runs the priors of that one model instead (a case model: its prior tasks' own priors, 03b's P2 rows).
Per policy: success, and of the failed episodes where they ended (the field expert's mode of the last
observation: approach, descend, hold, search, insert) and the final yaw error to the nearest fit (mean, rad).
Reads stage 01-02's artifacts; writes nothing but stdout (and --csv PATH, a table).

  python bench/prior_fit_rollouts.py [--shapes hexagon,square] [--model square] [--policies mean]
                                     [--csv out.csv] [key=value ...]
"""
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mprrl import infra  # noqa: F401, E402  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
from mprrl.infra import layout
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pybullet as p  # noqa: E402
import torch  # noqa: E402

from mprrl import domains  # noqa: E402
from mprrl.domains.peg.expert import field_mode, nearest_symmetric_yaw  # noqa: E402
from mprrl import config  # noqa: E402
from mprrl.infra import artifacts  # noqa: E402
from mprrl.learners import rollout  # noqa: E402

POLICIES = ("expert", "replay", "mean", "sample")


def model_of(cfg, shape, folder=None):
    """(folder, skill model) whose prior of `shape` is that shape's own: its oracle, the family card's diagonal
    (or the given model folder's)."""
    skills = Path(cfg.artifacts_dir) / "skills"
    cases = config.model_cases(cfg)
    if folder is None:
        folder = f"oracle_{shape}" if shape in cases else next(c for c, ps in cases.items() if shape in ps)
    return folder, loading.skill_model(artifacts.require(skills / folder / layout.SKILL_MODEL))


def snapshot(env):
    """The simulation's and the env's state: pybullet's saved state, the setpoint, the force, the step."""
    sim = env.sim
    return (p.saveState(physicsClientId=sim.client), sim.setpoint.copy(), sim.setpoint_yaw,
            sim.last_tau.copy(), env.force_z, env.t)


def restore(env, snap):
    sim = env.sim
    state, sim.setpoint, sim.setpoint_yaw, sim.last_tau, env.force_z, env.t = snap
    p.restoreState(state, physicsClientId=sim.client)
    p.removeState(state, physicsClientId=sim.client)


def expert_window(env, expert, obs, horizon, with_states=False):
    """The expert's next `horizon` actions from this state (the last one repeated if the episode ends), and
    (with_states) the observations they were taken at."""
    snap, actions, states = snapshot(env), [], []
    for _ in range(horizon):
        states.append(obs)
        actions.append(expert.act(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        if terminated or truncated:
            break
    restore(env, snap)
    pad = horizon - len(actions)
    actions, states = np.stack(actions + [actions[-1]] * pad), np.stack(states + [states[-1]] * pad)
    return (actions, states) if with_states else actions


def replay_actor(env, expert, vae):
    """The actor of the posterior mean skill of the expert's own next window (rollout's actor protocol)."""
    def choose(obs):
        actions, states = expert_window(env, expert, obs, vae.horizon, with_states=True)
        return vae.encode(torch.as_tensor(actions)[None], torch.as_tensor(states, dtype=torch.float32)[None])[0]
    return rollout.skill_actor(vae, choose)


def sample_actor(skill_model, prior, generator):
    """The actor of z ~ p(z | obs) of one prior."""
    net = skill_model["priors"][prior]

    def choose(obs):
        mean, log_std = net(rollout.as_batch(obs))
        return mean + log_std.exp() * torch.randn(mean.shape, generator=generator)
    return rollout.skill_actor(skill_model["vae"], choose)


def run(env, act, seed):
    """One episode of an actor (as rollout.episode); returns (success, last observation)."""
    obs, _ = env.reset(seed=seed)
    while True:
        for k in range(act.horizon):
            obs, _, terminated, truncated, info = env.step(act(obs, k))
            if terminated or truncated:
                return bool(info["success"]), obs


def shape_rows(cfg, domain, shape, seeds, policies=POLICIES, folder=None):
    """One row per policy: success and where the failures ended."""
    folder, model = model_of(cfg, shape, folder)
    env = domain.make_env(shape, cfg.env)
    expert, generator = domain.make_expert(env, cfg.demos), torch.Generator()
    expert_actor = lambda obs, k: expert.act(obs)
    expert_actor.horizon = 1
    actors = {"expert": expert_actor, "replay": replay_actor(env, expert, model["vae"]),
              "mean": rollout.prior_actor(model, shape), "sample": sample_actor(model, shape, generator)}
    rows = []
    for policy in policies:
        ends, yaw_errors, wins = Counter(), [], 0
        for seed in seeds:
            expert.reset(np.random.default_rng([seed, 1]))
            generator.manual_seed(seed)
            success, obs = run(env, actors[policy], seed)
            wins += success
            if not success:
                ends[field_mode(obs, shape, cfg.demos, cfg.env.workspace_yaw)] += 1
                yaw = float(obs[17])
                yaw_errors.append(abs(yaw - nearest_symmetric_yaw(yaw, shape, cfg.env.workspace_yaw)))
        rows.append(dict(shape=shape, model=folder, policy=policy, success=wins / len(seeds),
                         failed_ends=" ".join(f"{k}:{v}" for k, v in sorted(ends.items())),
                         failed_yaw_error=float(np.mean(yaw_errors)) if yaw_errors else 0.0))
        print(rows[-1], flush=True)
    env.close()
    return rows


def main():
    parser = config.make_parser(__doc__)
    parser.add_argument("--shapes", default="circle,hexagon,square,triangle", help="comma-separated shapes")
    parser.add_argument("--model", default=None,
                        help="the skill model (folder of artifacts_dir/skills) whose priors run; default: each "
                             "shape's own")
    parser.add_argument("--policies", default=",".join(POLICIES), help=f"comma-separated, of {', '.join(POLICIES)}")
    parser.add_argument("--csv", default=None, help="also write the table here")
    args, cfg = config.from_cli(parser)
    policies = args.policies.split(",")
    if not set(policies) <= set(POLICIES):
        parser.error(f"--policies {args.policies}: not of {', '.join(POLICIES)}")
    torch.set_num_threads(cfg.torch_threads)
    domain, seeds = domains.get(cfg.domain), artifacts.eval_reset_seeds(cfg.seed, cfg.gates.episodes)
    rows = [r for shape in args.shapes.split(",")
            for r in shape_rows(cfg, domain, shape, seeds, policies, args.model)]
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format="%.2f"))
    if args.csv:
        table.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
