"""Task weights: every mode sums to 1, hard-max is one-hot on the argmax, uniform at an episode's
start, and the per-skill rule (softmax averaged over the last skill's transitions). The weight rules:
the paper's keep next_skill_weights' numbers, the Bayes filter against a hand-computed sequence, the
oracle's calls, and the state a checkpoint carries."""
import math

import numpy as np
import pytest
import torch

from mprrl.learners import nets, weights
from mprrl.learners.weights import MODES, RULES, make_rule, next_skill_weights, task_weights, uniform_weights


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


# ---- the weight rules (make_rule): reset / update / state_dict ----
def random_skill(rng, n=10, obs_dim=4, act_dim=2):
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    act, step = rng.normal(size=(n, act_dim)), 0.1 * rng.normal(size=(n, obs_dim))
    return obs, act.astype(np.float32), obs + step.astype(np.float32)


@pytest.mark.parametrize("mode", MODES)
def test_the_papers_rules_keep_their_numbers(mode):
    """reset: uniform; update: next_skill_weights, bit for bit (a trained-shape discriminator, random skills)."""
    torch.manual_seed(0)
    disc = nets.Discriminator(4, 2, 3, [16, 16])
    rule = make_rule(mode, 3, discriminator=disc if mode != "uniform" else None)
    rng = np.random.default_rng(1)
    for episode in range(3):
        obs, act, nxt = random_skill(rng)
        w = rule.reset(obs[0])
        assert w.dtype == np.float32 and np.array_equal(w, uniform_weights(3))
        for skill in range(4):
            obs, act, nxt = random_skill(rng, n=10 - skill)  # a skill may end early
            expected = next_skill_weights(disc, obs, act, nxt, mode)
            got = rule.update(obs, act, nxt)
            assert got.dtype == np.float32 and np.array_equal(got, expected), (episode, skill)


def test_make_rule_refuses_what_it_cannot_build():
    disc = FixedLogits([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unknown weight rule"):
        make_rule("softmax", 3, discriminator=disc)
    with pytest.raises(ValueError, match="needs a discriminator"):
        make_rule("bayes", 3, bayes_decay=0.9, bayes_floor=0.05)
    with pytest.raises(ValueError, match="needs an oracle"):
        make_rule("oracle", 3)
    with pytest.raises(ValueError, match="tells 3 tasks apart"):
        make_rule("adaptive", 2, discriminator=disc)
    assert set(RULES) >= set(MODES)


def hand_bayes(logit_rows, decay, floor):
    """The filter written out with math's scalars, transition by transition (SPEC section 12)."""
    m = len(logit_rows[0])
    L = [0.0] * m
    for row in logit_rows:
        z = sum(math.exp(x) for x in row)
        p = [math.exp(x) / z for x in row]
        L = [decay * L[i] + math.log((1 - floor) * p[i] + floor / m) + math.log(m) for i in range(m)]
    z = sum(math.exp(x) for x in L)
    return [math.exp(x) / z for x in L]


def test_bayes_filter_against_a_hand_computed_sequence():
    skills = [[[0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 6.0, 0.0]],   # skill 1: one strong vote for task 1
              [[2.0, 0.0, -1.0], [2.0, 0.0, -1.0]],                    # skill 2 (ended early): task 0
              [[0.0, 0.0, 0.0]]]                                       # skill 3: no evidence, only decay
    disc = FixedLogits(skills[0])
    rule = make_rule("bayes", 3, discriminator=disc, bayes_decay=0.9, bayes_floor=0.05)
    obs = np.zeros((3, 4), np.float32)
    np.testing.assert_array_equal(rule.reset(obs[0]), uniform_weights(3))
    seen = []
    for logits in skills:
        disc.logits = torch.tensor(logits)
        n = len(logits)
        seen += logits
        w = rule.update(obs[:n], np.zeros((n, 2), np.float32), obs[:n])
        assert w.dtype == np.float32
        np.testing.assert_allclose(w, hand_bayes(seen, 0.9, 0.05), rtol=1e-6)  # carried across skills
    first = hand_bayes(skills[0], 0.9, 0.05)
    # reset: the evidence of the last episode is gone
    np.testing.assert_array_equal(rule.reset(obs[0]), uniform_weights(3))
    disc.logits = torch.tensor(skills[0])
    np.testing.assert_allclose(rule.update(obs, np.zeros((3, 2), np.float32), obs), first, rtol=1e-6)


def test_bayes_filter_with_no_floor_and_no_decay_is_the_product_of_the_softmaxes():
    """eps -> 0 and lambda = 1: w is the normalised product of the per-transition softmaxes (Bayes, a flat prior)."""
    logits = torch.tensor([[1.0, 0.0, -1.0], [0.0, 2.0, 0.5], [0.2, 0.1, 0.0]])
    rule = make_rule("bayes", 3, discriminator=FixedLogits(logits), bayes_decay=1.0, bayes_floor=1e-6)
    obs = np.zeros((3, 4), np.float32)
    rule.reset(obs[0])
    product = torch.softmax(logits, -1).prod(0)
    np.testing.assert_allclose(rule.update(obs, np.zeros((3, 2), np.float32), obs), product / product.sum(),
                               rtol=1e-4)


def test_rule_state_round_trips_through_a_checkpoint(tmp_path):
    """A rule restored from its state_dict (saved and loaded as stage 04 saves checkpoints) goes on identically."""
    from mprrl.infra import artifacts
    disc = FixedLogits([[0.5, -0.2, 0.1]] * 3)
    make = lambda: make_rule("bayes", 3, discriminator=disc, bayes_decay=0.9, bayes_floor=0.05)
    rule, obs, act = make(), np.zeros((3, 4), np.float32), np.zeros((3, 2), np.float32)
    rule.reset(obs[0])
    rule.update(obs, act, obs)
    artifacts.save_torch_checked(tmp_path / "ckpt.pt", {"rule": rule.state_dict()})
    restored = make()
    restored.load_state_dict(artifacts.load_torch_checked(tmp_path / "ckpt.pt")["rule"])
    np.testing.assert_array_equal(restored.state_dict()["log_evidence"], rule.state_dict()["log_evidence"])
    assert not np.allclose(restored.state_dict()["log_evidence"], 0)
    np.testing.assert_array_equal(restored.update(obs, act, obs), rule.update(obs, act, obs))
    for name, kw in [("adaptive", dict(discriminator=disc)), ("uniform", {}), ("oracle", dict(oracle=np.ones))]:
        stateless = make_rule(name, 3, **kw)
        stateless.load_state_dict(stateless.state_dict())  # nothing to carry, and that round-trips too


def test_oracle_rule_reads_the_start_and_each_skills_last_state():
    seen = []

    def oracle(obs):
        seen.append(obs.copy())
        return np.eye(3)[int(obs[0])]
    rule = make_rule("oracle", 3, oracle=oracle)
    np.testing.assert_array_equal(rule.reset(np.array([2.0, 0.0])), [0, 0, 1])
    obs = np.array([[2.0, 0.0], [1.0, 0.0]], np.float32)
    nxt = np.array([[1.0, 0.0], [0.0, 5.0]], np.float32)
    w = rule.update(obs, np.zeros((2, 2), np.float32), nxt)
    assert w.dtype == np.float32 and w.tolist() == [1, 0, 0]
    np.testing.assert_array_equal(seen[-1], nxt[-1])  # the state the next skill starts from


# ---- weights that are functions of the state, learned across episodes (LEARNING_RULES) ----
def net_rule(kind, disc, in_dim=4, **kw):
    settings = dict(in_scale=np.full(in_dim, 2.0, np.float32), features=None, hidden=[16, 16], lr=1e-2, steps=2,
                    batch_size=8, floor=0.05, discount=0.98, window=10, seed=3)
    return make_rule(kind, disc.num_tasks, discriminator=disc, net={**settings, **kw})


def hand_llr(row, floor):
    z = sum(math.exp(x) for x in row)
    return [math.log((1 - floor) * math.exp(x) / z + floor / len(row)) + math.log(len(row)) for x in row]


def test_evidence_to_go_and_local_evidence_against_a_hand_computation():
    """Four transitions of three tasks: E_t = sum_{k >= t} 0.5^(k - t) LLR_k cut at the end; L_t over the next 2."""
    llr = np.array([[1.0, 0.0, -1.0], [0.0, 2.0, 0.0], [0.5, 0.5, -3.0], [-1.0, 0.0, 4.0]])
    by_hand = [[1 + 0.5 * 0 + 0.25 * 0.5 + 0.125 * -1, 0 + 0.5 * 2 + 0.25 * 0.5 + 0, -1 + 0 + 0.25 * -3 + 0.125 * 4],
               [0 + 0.5 * 0.5 + 0.25 * -1, 2 + 0.5 * 0.5 + 0, 0 + 0.5 * -3 + 0.25 * 4],
               [0.5 + 0.5 * -1, 0.5 + 0, -3 + 0.5 * 4],
               [-1.0, 0.0, 4.0]]
    np.testing.assert_allclose(weights.evidence_to_go(llr, 0.5), by_hand, rtol=1e-12)
    np.testing.assert_allclose(weights.local_evidence(llr, 2), [llr[0] + llr[1], llr[1] + llr[2], llr[2] + llr[3],
                                                                 llr[3]], rtol=1e-12)
    np.testing.assert_allclose(weights.local_evidence(llr, 10), np.cumsum(llr[::-1], 0)[::-1], rtol=1e-12)


def test_transition_llr_is_the_floored_log_ratio():
    logits = [[2.0, 0.0, -9.0], [0.0, 0.0, 0.0]]
    got = weights.transition_llr(FixedLogits(logits), np.zeros((2, 4)), np.zeros((2, 2)), np.zeros((2, 4)), 0.05)
    np.testing.assert_allclose(got, [hand_llr(r, 0.05) for r in logits], rtol=1e-6, atol=1e-6)  # D's float32 softmax
    assert got.min() > math.log(0.05) - 1e-9 and np.allclose(got[1], 0, atol=1e-6)  # bounded below; flat D: nothing


@pytest.mark.parametrize("kind", weights.LEARNING_RULES)
def test_a_learning_rule_starts_uniform_and_learns_its_targets_from_finished_episodes(kind):
    """g's last layer is zero (w = 1/m everywhere) and nothing is learned before an episode ends; the finished
    episode's transitions with their targets (by hand, from the LLRs) become the data, and training lowers the loss."""
    logits = np.array([[3.0, 0.0, 0.0]] * 5 + [[0.0, 0.0, 0.0]] * 5, np.float32)  # evidence for task 0, then none
    disc, rng = FixedLogits(logits), np.random.default_rng(0)
    rule = net_rule(kind, disc)
    obs, act, nxt = random_skill(rng, n=10)
    np.testing.assert_allclose(rule.reset(obs[0]), uniform_weights(3), atol=0)
    w = rule.update(obs, act, nxt)  # the episode's data are not targets yet: no step
    np.testing.assert_allclose(w, uniform_weights(3), atol=0)
    assert len(rule.inputs) == 0
    rule.reset(obs[0])  # the episode is over: its 10 transitions join the data
    llr = np.array([hand_llr(r, 0.05) for r in logits])
    target = weights.evidence_to_go(llr, 0.98) if kind == "evidence" else weights.local_evidence(llr, 10)
    np.testing.assert_allclose(rule.targets.numpy(), target, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rule.inputs.numpy(), obs / 2.0, rtol=1e-6)  # obs / in_scale
    x, y = rule.inputs, rule.targets
    # cross-entropy's least value is the targets' entropy: what the training can remove lies above it
    least = 0.0 if kind == "evidence" else float(-(torch.softmax(y, -1) * torch.log_softmax(y, -1)).sum(-1).mean())
    loss = lambda: float(rule.loss(x, y).detach()) - least
    before = loss()
    with weights.frozen(rule):  # evaluation: acts, stores and learns nothing
        rule.update(obs, act, nxt)
    assert loss() == before and not rule.episode_llr
    for _ in range(100):
        rule.train_step()
    assert loss() < 0.5 * before
    # the first states (whose evidence ahead favours task 0 with either target) now weigh task 0 most
    assert rule.weights_at(obs[:3]).argmax(-1).tolist() == [0, 0, 0]


def test_a_learning_rule_reads_the_domains_features_and_leaves_the_global_rng_alone():
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    rule = net_rule("evidence", FixedLogits([[0.0, 1.0, 0.0]] * 4), features=lambda x: x[..., :2])
    assert torch.equal(torch.rand(3), expected)  # g's init drew from its own seed
    assert rule.net[0].in_features == 2 and rule.net_inputs(np.ones((4, 4))).shape == (4, 2)


@pytest.mark.parametrize("kind", weights.LEARNING_RULES)
def test_a_learning_rules_state_round_trips_through_a_checkpoint(tmp_path, kind):
    """Net, Adam, its RNG, the data and the running episode: a restored rule goes on with the same numbers."""
    from mprrl.infra import artifacts
    disc, rng = FixedLogits(np.random.default_rng(1).normal(size=(10, 3))), np.random.default_rng(0)
    rule = net_rule(kind, disc)
    skills = [random_skill(rng) for _ in range(4)]
    rule.reset(skills[0][0][0])
    for s in skills[:2]:
        rule.update(*s)
    rule.reset(skills[0][0][0])
    rule.update(*skills[2])  # a running episode's transitions are in the state too
    artifacts.save_torch_checked(tmp_path / "ckpt.pt", {"rule": rule.state_dict()})
    restored = net_rule(kind, disc, seed=99)
    restored.load_state_dict(artifacts.load_torch_checked(tmp_path / "ckpt.pt")["rule"])
    for r in (rule, restored):
        r.update(*skills[3])
        r.reset(skills[0][0][0])
        r.update(*skills[1])
    np.testing.assert_array_equal(restored.state_dict()["targets"], rule.state_dict()["targets"])
    for a, b in zip(rule.net.parameters(), restored.net.parameters()):
        assert torch.equal(a, b)
    assert not torch.equal(rule.net[-1].weight, torch.zeros_like(rule.net[-1].weight))


# ---- weights read from the agent's critic (CRITIC_RULES) ----
def tiny_critic(obs_dim=4, nz=2, seed=0):
    from mprrl.learners import sac
    torch.manual_seed(seed)
    return sac.TwinQ(obs_dim, nz, [8], in_scale=torch.full((obs_dim,), 2.0))


def critic_batch(rng, n=6, m=3, obs_dim=4, nz=2):
    f = lambda *shape: torch.as_tensor(rng.normal(size=shape), dtype=torch.float32)
    return {"obs": f(n, obs_dim), "next_obs": f(n, obs_dim), "prior_mean": f(n, m, nz), "next_prior_mean": f(n, m, nz),
            "prior_log_std": 0.3 * f(n, m, nz), "next_prior_log_std": 0.3 * f(n, m, nz)}


def test_the_critic_rule_is_the_softmax_of_each_priors_value_over_its_spread():
    """V_i(s) = min_j Q_j(s, mu_i(s)) by a loop over states and priors; tau = temperature x the batch's mean std of V
    across priors (population std); w = softmax(V / tau); uniform before any batch."""
    rng, critic = np.random.default_rng(0), tiny_critic()
    rule = make_rule("critic", 3, critic_temperature=0.5)
    rule.attach(critic, lambda obs: torch.zeros(3, 2))
    np.testing.assert_allclose(rule.reset(np.zeros(4, np.float32)), uniform_weights(3), atol=0)
    b = critic_batch(rng)
    w, next_w = rule.batch_weights(b)
    v = lambda obs, mu: torch.tensor([[float(critic(obs[k:k + 1], mu[k, i:i + 1]).min().detach()) for i in range(3)]
                                      for k in range(len(obs))])
    v_s, v_next = v(b["obs"], b["prior_mean"]), v(b["next_obs"], b["next_prior_mean"])
    spread = float(np.mean(np.std(v_s.numpy(), axis=1)))
    torch.testing.assert_close(w, torch.softmax(v_s / (0.5 * spread), -1))
    torch.testing.assert_close(next_w, torch.softmax(v_next / (0.5 * spread), -1))
    assert rule.state_dict() == {"spread": pytest.approx(spread)}
    # acting: the priors' means at the state the next skill starts from
    rule.attach(critic, lambda obs: b["prior_mean"][0])
    got = rule.update(np.zeros((2, 4)), np.zeros((2, 2)), np.stack([np.zeros(4), b["obs"][0].numpy()]))
    np.testing.assert_allclose(got, w[0].numpy(), rtol=1e-5)


def aspire_rule(seed=0, **kw):
    settings = dict(in_scale=np.full(4, 2.0, np.float32), hidden=[16], lr=1e-2, temperature=0.5, samples=4, lam=1.0,
                    lam_min=1e-3, anneal_updates=10, seed=seed)
    return make_rule("aspire", 3, aspire={**settings, **kw})


def test_aspire_anneals_lambda_linearly_and_its_loss_is_the_published_one():
    rule = aspire_rule(lam=2.0)
    for t, expected in [(0, 2.0), (5, 2.0 * (1e-3 + (1 - 1e-3) * 0.5)), (10, 2e-3), (50, 2e-3)]:
        rule.updates = t
        assert rule.penalty_scale() == pytest.approx(expected)
    # the loss by hand: w = softmax(f(s / 2) / 0.5); z = mu* + sigma* eps with eps the rule's own draws
    rng, critic = np.random.default_rng(1), tiny_critic()
    rule = aspire_rule()
    rule.attach(critic)
    b = critic_batch(rng)
    state = rule.generator.get_state()
    got = rule.loss(b)
    w = torch.softmax(rule.net(b["obs"] / 2.0) / 0.5, -1)
    mu, log_std = nets.product_prior(b["prior_mean"], b["prior_log_std"], w)
    eps = torch.randn((4, *mu.shape), generator=torch.Generator().set_state(state))
    q = torch.stack([critic(b["obs"], mu + log_std.exp() * e).min(0).values for e in eps])
    torch.testing.assert_close(got, -q.mean() + 1.0 * ((w - 1 / 3) ** 2).mean())


def test_aspire_moves_its_weights_towards_the_prior_the_critic_values_and_leaves_the_critic_alone():
    """A critic that pays for skills near prior 0's mean: the weight module learns to weigh prior 0 at every state,
    its gradients reach f only, and it starts from its own seed without drawing from the global RNG."""
    rng = np.random.default_rng(2)
    b = critic_batch(rng, n=64)
    b["prior_mean"] = torch.tensor([[3.0, 3.0], [-3.0, 0.0], [0.0, -3.0]]).expand(64, 3, 2).clone()

    class NearPriorZero(torch.nn.Module):
        def forward(self, obs, z):  # [n_q, B]: 0 at prior 0's mean, falling off around it
            return -((z - 3.0) ** 2).sum(-1).expand(2, -1)
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    rule = aspire_rule()
    assert torch.equal(torch.rand(3), expected)
    critic = tiny_critic()
    before = [p.clone() for p in critic.parameters()]
    rule.attach(critic)
    rule.loss(b)  # the real critic builds a graph without touching its parameters' grads
    rule.attach(NearPriorZero())
    w0 = rule.batch_weights(b)[0][:, 0].mean()
    for _ in range(60):
        rule.learn(b)
    assert rule.updates == 60 and rule.batch_weights(b)[0][:, 0].mean() > max(0.9, w0 + 0.3)
    assert all(torch.equal(p, q) and p.grad is None for p, q in zip(critic.parameters(), before))


@pytest.mark.parametrize("kind", weights.CRITIC_RULES)
def test_a_critic_rules_state_round_trips_through_a_checkpoint(tmp_path, kind):
    from mprrl.infra import artifacts
    rng, critic = np.random.default_rng(3), tiny_critic()
    rule = aspire_rule() if kind == "aspire" else make_rule("critic", 3, critic_temperature=1.0)
    rule.attach(critic, lambda obs: torch.zeros(3, 2))
    batches = [critic_batch(rng) for _ in range(3)]
    for b in batches[:2]:
        rule.batch_weights(b)
        if kind == "aspire":
            rule.learn(b)
    artifacts.save_torch_checked(tmp_path / "ckpt.pt", {"rule": rule.state_dict()})
    restored = aspire_rule(seed=9) if kind == "aspire" else make_rule("critic", 3, critic_temperature=1.0)
    restored.load_state_dict(artifacts.load_torch_checked(tmp_path / "ckpt.pt")["rule"])
    restored.attach(critic, lambda obs: torch.zeros(3, 2))
    for r in (rule, restored):
        if kind == "aspire":
            r.learn(batches[2])
    for a, b in zip(rule.batch_weights(batches[2]), restored.batch_weights(batches[2])):
        assert torch.equal(a, b)
