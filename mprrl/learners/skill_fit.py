"""How well a skill prior fits its demos: stage 02's fit metrics, per window and summed up.

Per H-step window (start obs s, demo actions a): the NLL -log p(z_q | s) of the posterior mean skill
z_q = mean q(z | a) under the prior, and for each of the domain's FIT_CHANNELS (optional, e.g. the peg's
yaw command) the channel summed over the window's H actions three ways: the demo's own, decoded from the
prior's mean skill, decoded from z_q (the posterior replay, the VAE's share of an error). A window counts
for a channel's agreement only where the demo's sum is above skills.fit_min_channel_sum in size.
"""
import numpy as np
import pandas as pd
import torch

from mprrl.learners import nets


@torch.no_grad()
def window_fit(vae, prior, obs, actions, states, channels):
    """{column: [W] array} of every window: nll, and per channel <c>_demo, <c>_prior, <c>_replay sums. A
    closed-loop decoder decodes at the demo's own states (states [W, H, obs_dim])."""
    q_mean = vae.encode(actions, states)[0]
    p_mean, p_log_std = prior(obs)
    out = {"nll": nets.gaussian_nll(q_mean, p_mean, p_log_std).numpy()}
    from_prior, replayed = vae.decode(p_mean, states), vae.decode(q_mean, states)
    for name, index in channels.items():
        out[f"{name}_demo"] = actions[:, :, index].sum(1).numpy()
        out[f"{name}_prior"] = from_prior[:, :, index].sum(1).numpy()
        out[f"{name}_replay"] = replayed[:, :, index].sum(1).numpy()
    return out


def sign_agreement(decoded, demo, min_abs):
    """(share of windows with |demo| > min_abs whose decoded sum has the demo's sign, how many windows)."""
    counted = np.abs(demo) > min_abs
    n = int(counted.sum())
    agree = float((np.sign(decoded[counted]) == np.sign(demo[counted])).mean()) if n else float("nan")
    return agree, n


def fit_summary(table, channels, min_abs):
    """[(metric, value)] of one prior's windows of one split: fit_nll, and per channel fit_<c>_windows (windows
    counted) and, if any, fit_<c>_agree (prior mean) and replay_<c>_agree (posterior mean)."""
    rows = [("fit_nll", float(np.mean(table["nll"]))), ("fit_windows", len(table))]
    for name in channels:
        agree, n = sign_agreement(table[f"{name}_prior"].to_numpy(), table[f"{name}_demo"].to_numpy(), min_abs)
        replay, _ = sign_agreement(table[f"{name}_replay"].to_numpy(), table[f"{name}_demo"].to_numpy(), min_abs)
        rows.append((f"fit_{name}_windows", n))
        rows += [(f"fit_{name}_agree", agree), (f"replay_{name}_agree", replay)] if n else []
    return rows


def fit_tables(vae, priors, parts, channels):
    """One DataFrame of every window a prior was fitted to or held out from: columns prior, split, task,
    episode, step and window_fit's. priors: {name: (prior, [tasks whose windows it reads])};
    parts: {split: {task: dict(obs, actions, states, episode, step)}}."""
    frames = []
    for split, data in parts.items():
        for name, (prior, tasks) in priors.items():
            for task in tasks:
                d = data[task]
                fit = window_fit(vae, prior, d["obs"], d["actions"], d["states"], channels)
                ids = dict(prior=name, split=split, task=task, episode=np.asarray(d["episode"]),
                           step=np.asarray(d["step"]))
                frames.append(pd.DataFrame({**ids, **fit}))
    return pd.concat(frames, ignore_index=True)


def fit_rows(table, channels, min_abs):
    """[(prior, split, metric, value)] of fit_tables' table, every prior and split."""
    rows = []
    for (prior, split), t in table.groupby(["prior", "split"], sort=False):
        rows += [(prior, split, metric, value) for metric, value in fit_summary(t, channels, min_abs)]
    return rows


def best_restart(table):
    """(the kept restart, each restart's worst success) of a table of rows (restart, prior, success): the restart
    whose worst own prior succeeds most, the earliest of equals, so a tie keeps restart 0, the single training."""
    worst = table.groupby("restart")["success"].min().sort_index()
    return int(worst.idxmax()), worst  # idxmax: the first of the maxima
