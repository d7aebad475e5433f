"""Task weights w_i over the m prior tasks (SPEC section 5); every mode's weights sum to 1.

  adaptive  softmax of the discriminator's logits
  hardmax   one-hot of the most likely prior task
  uniform   1/m for every prior task

During RL the weights for the next skill come from the last skill's H transitions (open choice,
made here): the discriminator's softmax averaged over those transitions, p = mean_t softmax(D(s_t,
a_t, s_t+1)); adaptive uses p, hardmax the one-hot of argmax p. Averaging (rather than using only
the very last transition) smooths one-step noise, and a skill that touched the hole in any of its
steps still counts: in free space D is near uniform, so contact steps decide the argmax. At an
episode's start there is no transition yet and the weights are uniform.
"""
import numpy as np
import torch

MODES = ("adaptive", "hardmax", "uniform")


def task_weights(logits, mode):
    """logits [..., m] (torch) -> weights [..., m], each row summing to 1."""
    if mode == "adaptive":
        return torch.softmax(logits, dim=-1)
    if mode == "hardmax":
        return torch.nn.functional.one_hot(logits.argmax(-1), logits.shape[-1]).to(logits.dtype)
    if mode == "uniform":
        return torch.full_like(logits, 1.0 / logits.shape[-1])
    raise ValueError(f"unknown weight mode {mode!r}; expected one of {MODES}")


def uniform_weights(m):
    """The weights at an episode's start: 1/m each, float32 [m]."""
    return np.full(m, 1.0 / m, dtype=np.float32)


@torch.no_grad()
def next_skill_weights(discriminator, obs, act, next_obs, mode):
    """The weights for the next skill from the last skill's transitions.

    obs, next_obs [n, obs_dim] and act [n, act_dim] (numpy or torch; n = the transitions of the
    skill just executed, H or fewer) -> float32 numpy [m]. See the module docstring for the rule.
    """
    m = discriminator.num_tasks
    if mode == "uniform":
        return uniform_weights(m)
    as_tensor = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32)).reshape(-1, x.shape[-1])
    probs = torch.softmax(discriminator(as_tensor(obs), as_tensor(act), as_tensor(next_obs)), dim=-1)
    mean_probs = probs.mean(0)
    return task_weights(mean_probs.log(), mode).numpy().astype(np.float32)
