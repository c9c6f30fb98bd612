"""Planner correctness: H = 0 is the actor, batching equals brute force, terminal term exact."""
import numpy as np
import pytest
import torch

from gtmbmf_ros.core.networks import Actor, Critic, WorldModel
from gtmbmf_ros.core.planner import plan, policy_sequence, sample_sequences, score_sequences

OBS, ACT, GAMMA = 3, 2, 0.9


@pytest.fixture
def nets():
    torch.manual_seed(0)
    low, high = torch.tensor([-2.0, -1.0]), torch.tensor([2.0, 1.0])
    actor = Actor(OBS, ACT, [16], low, high)
    model = WorldModel(OBS, ACT, [16], termination_head=False)
    critic = Critic(OBS, ACT, [16])
    return actor, Actor(OBS, ACT, [16], low, high), critic, model, low, high


def test_horizon_zero_returns_actor_exactly(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(7, OBS)
    p = plan(s, 0, 20, model, actor, actor_t, critic, GAMMA, low, high)
    assert torch.equal(p.action, actor(s).detach())


def brute_force_score(s0, seq, model, actor_t, critic_t, terminal=True):
    s, total = s0.unsqueeze(0), 0.0
    for t in range(seq.shape[0]):
        s, r, _ = model.step(s, seq[t].unsqueeze(0))
        total += GAMMA ** t * float(r)
    if terminal:
        total += GAMMA ** seq.shape[0] * float(critic_t(s, actor_t(s)))
    return total


def test_batched_best_equals_brute_force(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(5, OBS)
    g = torch.Generator().manual_seed(3)
    out = plan(s, 4, 12, model, actor, actor_t, critic, GAMMA, low, high, generator=g,
               keep_samples=True)
    for b in range(5):
        with torch.no_grad():
            scores = [brute_force_score(s[b], out.sequences[b, k], model, actor_t, critic)
                      for k in range(12)]
        best = int(np.argmax(scores))
        assert out.best_score[b].item() == pytest.approx(scores[best], rel=1e-5, abs=1e-5)
        assert torch.equal(out.action[b], out.sequences[b, best, 0])
        assert torch.allclose(out.scores[b], torch.tensor(scores), atol=1e-5)


def test_terminal_term_is_exactly_gamma_h_q(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(4, OBS)
    seqs = sample_sequences(4, 6, 3, low, high, torch.Generator().manual_seed(1))
    with_v = score_sequences(s, seqs, model, actor_t, critic, GAMMA, terminal_value=True)
    without = score_sequences(s, seqs, model, actor_t, critic, GAMMA, terminal_value=False)
    with torch.no_grad():
        sh = s.unsqueeze(1).expand(4, 6, OBS).reshape(24, OBS)
        for t in range(3):
            sh, _, _ = model.step(sh, seqs.reshape(24, 3, ACT)[:, t])
        expected = (GAMMA ** 3) * critic(sh, actor_t(sh)).view(4, 6)
    assert torch.allclose(with_v - without, expected, atol=1e-5)
    assert not torch.allclose(expected, torch.zeros_like(expected))


def test_sequences_respect_action_box(nets):
    *_, low, high = nets
    seqs = sample_sequences(8, 50, 5, low, high)
    assert (seqs >= low).all() and (seqs <= high).all()


def test_predicted_termination_stops_reward_and_value():
    torch.manual_seed(0)
    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    model = WorldModel(2, 1, [8], termination_head=True)
    torch.nn.init.constant_(model.termination[-1].bias, 50.0)   # always "terminated"
    torch.nn.init.zeros_(model.termination[-1].weight)
    actor, critic = Actor(2, 1, [8], low, high), Critic(2, 1, [8])
    s = torch.randn(3, 2)
    seqs = sample_sequences(3, 4, 3, low, high)
    score = score_sequences(s, seqs, model, actor, critic, GAMMA, terminal_value=True)
    _, r0, _ = model.step(s.repeat_interleave(4, 0), seqs.reshape(12, 3, 1)[:, 0])
    assert torch.allclose(score, r0.view(3, 4), atol=1e-6)   # only the first reward counts


# -- plan_sampling = policy / mixed (beyond the paper) ---------------------------------------
def test_policy_sampling_zero_noise_is_the_online_actor(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(6, OBS)
    g = torch.Generator().manual_seed(0)
    out = plan(s, 3, 10, model, actor, actor_t, critic, GAMMA, low, high, generator=g,
               keep_samples=True, sampling="policy", noise=0.0)
    with torch.no_grad():
        assert torch.allclose(out.action, actor(s))          # the online actor, not mu'
        assert not torch.allclose(out.action, actor_t(s))
    base = policy_sequence(s, 3, model, actor)
    assert torch.allclose(out.sequences, base.expand_as(out.sequences))


def test_policy_sampling_perturbs_around_the_actor_and_never_loses_to_it(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(8, OBS)
    g = torch.Generator().manual_seed(2)
    out = plan(s, 4, 200, model, actor, actor_t, critic, GAMMA, low, high, generator=g,
               keep_samples=True, sampling="policy", noise=0.1)
    base = policy_sequence(s, 4, model, actor)
    assert torch.equal(out.sequences[:, 0], base[:, 0])      # sample 0 is unperturbed
    assert (out.sequences >= low).all() and (out.sequences <= high).all()
    dev = (out.sequences - base) / ((high - low) / 2)
    assert 0.05 < dev[:, 1:].std().item() < 0.12             # std ~ noise (a little clipping)
    base_score = score_sequences(s, base, model, actor_t, critic, GAMMA)[:, 0]
    assert (out.best_score >= base_score - 1e-6).all()
    assert (out.best_score > base_score + 1e-6).any()        # it improves on mu somewhere


def test_mixed_sampling_is_half_local_half_uniform(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(5, OBS)
    g = torch.Generator().manual_seed(4)
    out = plan(s, 2, 400, model, actor, actor_t, critic, GAMMA, low, high, generator=g,
               keep_samples=True, sampling="mixed", noise=0.05)
    base = policy_sequence(s, 2, model, actor)
    local, glob = out.sequences[:, :200] - base, out.sequences[:, 200:]
    half = (high - low) / 2
    assert (local.abs() / half).max() < 0.4                  # 8 sigma
    u = (glob - low) / (high - low)                         # uniform in the box
    assert abs(u.mean().item() - 0.5) < 0.02 and abs(u.var().item() - 1 / 12) < 0.01
    assert torch.equal(out.sequences[:, 0], base[:, 0])


def test_unknown_sampling_is_rejected(nets):
    actor, actor_t, critic, model, low, high = nets
    with pytest.raises(ValueError):
        plan(torch.randn(2, OBS), 2, 4, model, actor, actor_t, critic, GAMMA, low, high,
             sampling="cem")
