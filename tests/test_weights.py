"""Task weights: every mode sums to 1, hard-max is one-hot on the argmax, uniform at an episode's
start, and the per-skill rule (softmax averaged over the last skill's transitions)."""
import numpy as np
import pytest
import torch

from learners.weights import MODES, next_skill_weights, task_weights, uniform_weights


class FixedLogits(torch.nn.Module):
    """A stand-in discriminator returning given logits, one row per transition, in order."""

    def __init__(self, logits):
        super().__init__()
        self.logits = torch.as_tensor(logits, dtype=torch.float32)
        self.num_tasks = self.logits.shape[-1]
        self.calls = 0

    def forward(self, obs, act, next_obs):
        self.calls += 1
        assert obs.shape[0] == act.shape[0] == next_obs.shape[0] == len(self.logits)
        return self.logits


@pytest.mark.parametrize("mode", MODES)
def test_weights_sum_to_one(mode):
    logits = 5 * torch.randn(100, 3, generator=torch.Generator().manual_seed(0))
    w = task_weights(logits, mode)
    assert w.shape == logits.shape and (w >= 0).all()
    torch.testing.assert_close(w.sum(-1), torch.ones(100))
    torch.testing.assert_close(task_weights(logits[0], mode).sum(), torch.tensor(1.0))  # unbatched too


def test_modes_are_softmax_onehot_uniform():
    logits = torch.tensor([[2.0, 0.5, -1.0], [0.0, 3.0, 2.9], [-5.0, -5.0, 1.0]])
    torch.testing.assert_close(task_weights(logits, "adaptive"), torch.softmax(logits, -1))
    hard = task_weights(logits, "hardmax")
    assert hard.tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    torch.testing.assert_close(task_weights(logits, "uniform"), torch.full((3, 3), 1 / 3))
    with pytest.raises(ValueError):
        task_weights(logits, "softmax")


def test_uniform_at_episode_start():
    for m in (1, 3, 4):
        w = uniform_weights(m)
        assert w.dtype == np.float32 and w.shape == (m,)
        np.testing.assert_allclose(w, 1 / m)
        assert abs(w.sum() - 1) < 1e-6


def test_next_skill_weights_average_the_softmax_over_the_skill():
    # Two transitions mildly favour task 0, one strongly favours task 1: the averaged softmax (the
    # rule) favours task 1, where a per-transition majority vote would pick task 0.
    logits = np.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 6.0, 0.0]], np.float32)
    disc = FixedLogits(logits)
    obs, act = np.zeros((3, 19), np.float32), np.zeros((3, 8), np.float32)
    expected = torch.softmax(torch.as_tensor(logits), -1).mean(0).numpy()
    adaptive = next_skill_weights(disc, obs, act, obs, "adaptive")
    np.testing.assert_allclose(adaptive, expected, rtol=1e-5)
    assert adaptive.dtype == np.float32 and abs(adaptive.sum() - 1) < 1e-6
    assert next_skill_weights(disc, obs, act, obs, "hardmax").tolist() == [0, 1, 0]
    # torch inputs work the same
    np.testing.assert_allclose(next_skill_weights(disc, torch.zeros(3, 19), torch.zeros(3, 8), torch.zeros(3, 19),
                                                  "adaptive"), expected, rtol=1e-5)
    calls = disc.calls
    np.testing.assert_allclose(next_skill_weights(disc, obs, act, obs, "uniform"), 1 / 3)
    assert disc.calls == calls  # uniform does not consult the discriminator


def test_next_skill_weights_single_transition():
    disc = FixedLogits([[1.0, 2.0, 3.0]])
    w = next_skill_weights(disc, np.zeros(19), np.zeros(8), np.zeros(19), "adaptive")  # 1-d inputs
    np.testing.assert_allclose(w, torch.softmax(torch.tensor([1.0, 2.0, 3.0]), -1).numpy(), rtol=1e-5)
