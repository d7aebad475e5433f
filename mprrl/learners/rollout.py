"""The deterministic policy of a stage-04 run, rebuilt from its checkpoint, and one episode of it.

Stage 05 uses it for the rollout videos and the weights the agent saw. An episode here is stage 04's
evaluation episode: flat methods act with tanh(mean) every step; skill-space methods take the mean z of
pi(z|s) every H actions and run skill z through the case's skill decoder (nets.skill_policy: open loop,
or closed loop at each step's observation; a skill ends early if the episode does). The task weights do
not change the mean z of a policy that starts as a prior's copy, so no discriminator is needed for those; a
policy with the weighted-prior start (the _wps methods) reads the weights and the priors at s, so its actor
tracks the weights as stage 04 does (methods.weighted_prior_rule: the method's weight rule, with the state its checkpoint holds).

An actor is act(obs, k) -> the action at step k of the current decision (k = 0 chooses), with
act.horizon its decision length: H for skill-space actors, 1 for flat ones.
"""

import numpy as np
import torch

from mprrl.learners import nets, sac, weights


def policy_from_state(state, flat):
    """A GaussianMLP (pi(z|s)) or SquashedGaussianActor (flat) with the layer sizes of its state_dict."""
    weights = [v for k, v in state.items() if k.endswith(".weight")]  # Linear layers in order
    in_dim, out_dim, hidden = weights[0].shape[1], weights[-1].shape[0] // 2, [w.shape[0] for w in weights[:-1]]
    policy = (nets.SquashedGaussianActor if flat else nets.GaussianMLP)(in_dim, out_dim, hidden)
    policy.load_state_dict(state)  # in_scale (OBS_SCALE) is a buffer of the state_dict
    return policy.eval()


def as_batch(obs):
    return torch.as_tensor(obs, dtype=torch.float32)[None]


def skill_actor(vae, choose):
    """An actor (module docstring) that picks z = choose(obs) [1, latent_dim] at k = 0 (obs as the env gives it)
    and runs skill z through the decoder for vae.horizon steps."""
    current = {}

    @torch.no_grad()
    def act(obs, k):
        if k == 0:
            current["skill"] = nets.skill_policy(vae, choose(obs))
        return current["skill"](obs, k)
    act.horizon = vae.horizon
    return act


def weighted_prior_actor(vae, policy, priors, rule):
    """The actor of a weighted-prior-start policy (nets.WeightedPriorPolicy): at each decision, the mean z of pi at
    the priors' Gaussians and the weights there; the weights are rule.reset(obs) at an episode's start (act.reset(),
    which `episode` calls, starts afresh) and then rule.update(the last skill's transitions), as in stage 04's
    evaluation episodes (the rule frozen: a learning one stores and learns nothing)."""
    track = {}

    def reset():
        track.update(w=None, obs=[], actions=[])

    def choose(obs):
        x = as_batch(obs)
        p_mean, p_log_std = (torch.cat(g)[None] for g in zip(*(p(x) for p in priors)))  # [1, m, nz]
        return policy(x, p_mean, p_log_std, torch.as_tensor(track["w"])[None])[0]
    skill = skill_actor(vae, choose)

    def act(obs, k):
        with weights.frozen(rule):
            if track["w"] is None:  # the episode's first skill
                track["w"] = rule.reset(obs)
            elif k == 0:  # a new skill: its weights from the last one's transitions
                track["w"] = rule.update(np.array(track["obs"]), np.array(track["actions"]),
                                         np.array(track["obs"][1:] + [obs]))
                track["obs"], track["actions"] = [], []
        track["obs"].append(obs)
        track["actions"].append(skill(obs, k))
        return track["actions"][-1]
    reset()
    act.horizon, act.reset, act.track = vae.horizon, reset, track  # track["w"]: the weights it acts with now
    return act


def restore_rule(checkpoint, rule, priors=None):
    """The weight rule with the state the run's checkpoint holds (what it learned across episodes: nothing, for most
    rules); a rule that reads the critic (weights.CRITIC_RULES) gets the run's critic and, for acting, the priors'
    means at s from `priors` (the skill model's, in the rule's order)."""
    rule.load_state_dict(checkpoint["rule"])
    if hasattr(rule, "attach"):
        means = None if priors is None else (lambda obs: torch.cat([p(as_batch(obs))[0] for p in priors]))
        rule.attach(sac.twin_q_from_state(checkpoint["agent"]["critic"]), means)
    return rule


def replay_weights(checkpoint, rule):
    """(obs [n, d], w [n, m], priors' mean and log std [n, m, nz]) of the run's replay buffer, w as the learner last
    used it: a rule of weights.FRESH_RULES (restore_rule'd) at today's w(s), else the weights stored."""
    data = checkpoint["buffer"]["data"]
    w = rule.weights_at(data["obs"], data["prior_mean"]) if rule is not None else data["w"]
    return data["obs"], w, data["prior_mean"], data["prior_log_std"]


def deterministic_actor(checkpoint, spec, skill_model=None, weights_at=None):
    """The run's deterministic actor: tanh(mean) every step (flat) or the skill of the mean z every H steps.

    checkpoint: a stage-04 checkpoint.pt as loaded (ckpt["agent"]["policy"] is the policy's state_dict
    for both kinds); spec: the run's method (its learner and start: methods.Method); skill_model:
    loading.skill_model's dict, for skill-space methods; weights_at: (prior tasks, rule) of
    methods.weighted_prior_rule, for the weighted-prior start."""
    flat = spec.learner == "flat"
    if spec.start == "weighted_prior":
        state = checkpoint["agent"]["policy"]
        weights_ = [v for k, v in state.items() if k.endswith(".weight")]
        policy = nets.WeightedPriorPolicy(weights_[0].shape[1], weights_[-1].shape[0] // 2,
                                          [w.shape[0] for w in weights_[:-1]])
        policy.load_state_dict(state)
        shapes, rule = weights_at
        priors = [skill_model["priors"][s] for s in shapes]
        return weighted_prior_actor(skill_model["vae"], policy.eval(), priors, restore_rule(checkpoint, rule, priors))
    policy = policy_from_state(checkpoint["agent"]["policy"], flat)
    if not flat:
        return skill_actor(skill_model["vae"], lambda obs: policy(as_batch(obs))[0])

    @torch.no_grad()
    def act(obs, k):
        return policy.act(as_batch(obs))[0].numpy()
    act.horizon = 1
    return act


def episode(env, act, reset_seed, on_step=None):
    """One episode from env.reset(seed=reset_seed); on_step(t, info) after the reset (t = 0) and after
    each action. Returns return, steps, success and env.EPISODE_INFO (summed as stage 04 sums them)."""
    obs, info = env.reset(seed=reset_seed)
    if hasattr(act, "reset"):  # an actor that tracks the task weights starts them afresh
        act.reset()
    if on_step is not None:
        on_step(0, info)
    ep_return, t, done = 0.0, 0, False
    while not done:
        chunk_return = 0.0  # stage 04 adds a skill's summed reward to the return (same float sums)
        for k in range(act.horizon):
            obs, reward, terminated, truncated, info = env.step(act(obs, k))
            chunk_return, t = chunk_return + reward, t + 1
            if on_step is not None:
                on_step(t, info)
            if terminated or truncated:
                done = True
                break
        ep_return += chunk_return
    return {"return": ep_return, "steps": t, "success": bool(info["success"]),
            **{key: float(info[key]) for key in env.EPISODE_INFO}}


def prior_actor(skill_model, prior):
    """The actor of one prior's mean skill: the high-level policy fixed at that prior.
    prior: a name of skill_model["priors"], or a function obs -> name (the prior chosen by the state)."""
    priors = skill_model["priors"]
    chosen = lambda obs: priors[prior(obs) if callable(prior) else prior]
    return skill_actor(skill_model["vae"], lambda obs: chosen(obs)(as_batch(obs))[0])


def product_actor(skill_model, priors):
    """The actor of the mean of the uniform product prior of these priors (names of skill_model["priors"]): the
    multi-prior policy's centre with equal weights, p* prop. to prod_i p_i^(1/m)."""
    models = [skill_model["priors"][p] for p in priors]

    def choose(obs):
        obs = as_batch(obs)
        mean, log_std = (torch.stack(g, 1) for g in zip(*(prior(obs) for prior in models)))  # [1, m, nz]
        return sac.product_prior(mean, log_std, torch.full((1, len(models)), 1 / len(models)))[0]
    return skill_actor(skill_model["vae"], choose)


def success_rate(env, act, reset_seeds):
    """The share of episodes from these reset seeds that succeed."""
    return sum(episode(env, act, seed)["success"] for seed in reset_seeds) / len(reset_seeds)
