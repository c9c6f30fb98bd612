"""World-model fitting, checkpoints and reproducibility of the agent."""
import pickle

import numpy as np
import pytest
import torch

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from gtmbmf_ros.core.config import Config
from gtmbmf_ros.core.model_learning import model_step, refresh_normalizers
from gtmbmf_ros.core.networks import WorldModel
from gtmbmf_ros.core.replay_buffer import ReplayBuffer


def test_dynamics_learning_fits_a_known_linear_system():
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    A = np.array([[0.9, 0.2], [-0.1, 0.95]])
    B = np.array([[0.0], [0.5]])
    buf = ReplayBuffer(2, 1, 5000)
    for _ in range(4000):
        s, a = rng.normal(size=2), rng.uniform(-1, 1, size=1)
        s2 = A @ s + B @ a
        buf.add(s, a, float(-s @ s), s2, False, False)
    model = WorldModel(2, 1, [64])
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    refresh_normalizers(model, buf)
    for _ in range(1500):
        model_step(model, opt, buf.sample(256, rng))
    s = torch.tensor(rng.normal(size=(200, 2)), dtype=torch.float32)
    a = torch.tensor(rng.uniform(-1, 1, size=(200, 1)), dtype=torch.float32)
    with torch.no_grad():
        pred, r, _ = model.step(s, a)
    true = s @ torch.tensor(A.T, dtype=torch.float32) + a @ torch.tensor(B.T, dtype=torch.float32)
    rel = (pred - true).pow(2).mean() / true.pow(2).mean()
    assert rel < 1e-3, f"relative dynamics error {rel:.2e}"
    r_true = -(s * s).sum(1)
    assert (r - r_true).pow(2).mean() / r_true.var() < 0.05


def small_cfg(**learn) -> Config:
    cfg = Config()
    cfg.model.actor_hidden = cfg.model.critic_hidden = [32, 32]
    cfg.model.model_hidden = [32]
    cfg.learn.batch_size, cfg.learn.learning_starts, cfg.learn.random_steps = 32, 32, 50
    cfg.schedule.pretrain_episodes, cfg.schedule.horizon, cfg.schedule.reduce_every = 1, 3, 1
    for k, v in learn.items():
        setattr(cfg.learn, k, v)
    return cfg


def drive(agent: Agent, steps: int, seed: int = 0, episode_len: int = 40) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    actions = []
    obs = rng.normal(size=3).astype(np.float32)
    for t in range(steps):
        a = agent.act(obs, explore=True)
        nxt = (0.9 * obs + 0.1 * np.concatenate([a, a, a])).astype(np.float32)
        agent.observe(obs, a, float(-np.sum(obs ** 2)), nxt, False, (t + 1) % episode_len == 0)
        agent.update()
        actions.append(a)
        obs = nxt
        if (t + 1) % episode_len == 0:
            agent.end_episode()
            obs = rng.normal(size=3).astype(np.float32)
    return actions


def make_agent(seed=0):
    torch.manual_seed(seed)
    return Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), small_cfg(),
                 seed)


def test_short_seeded_run_is_reproducible():
    a1, a2 = make_agent(), make_agent()
    x1, x2 = drive(a1, 200), drive(a2, 200)
    assert np.array_equal(np.array(x1), np.array(x2))
    for k, v in a1.actor.state_dict().items():
        assert torch.equal(v, a2.actor.state_dict()[k])
    assert a1.schedule.stage == 3, "the run should have walked through all stages"
    a3 = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), small_cfg(), 1)
    assert not np.array_equal(np.array(drive(a3, 200)), np.array(x1))


def test_checkpoint_round_trip_restores_outputs_schedule_and_future(tmp_path):
    a = make_agent()
    drive(a, 100)
    save_checkpoint(tmp_path / "c.pt", {"agent": a.state_dict()})
    b = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), small_cfg(), 99)
    b.load_state_dict(load_checkpoint(tmp_path / "c.pt")["agent"])
    s = torch.randn(10, 3)
    for net in ("actor", "critic", "actor_t", "critic_t"):
        x = (s,) if "actor" in net else (s, torch.ones(10, 1))
        assert torch.equal(getattr(a, net)(*x), getattr(b, net)(*x))
    assert torch.equal(a.model.step(s, torch.ones(10, 1))[0], b.model.step(s, torch.ones(10, 1))[0])
    assert b.schedule.state == a.schedule.state and len(b.buffer) == len(a.buffer)
    assert b.env_steps == a.env_steps
    # identical futures: optimiser moments, buffer, RNG states all came back
    state = torch.get_rng_state()
    fa = drive(a, 60, seed=5)
    torch.set_rng_state(state)
    fb = drive(b, 60, seed=5)
    assert np.array_equal(np.array(fa), np.array(fb))


def test_checkpoint_write_is_atomic_and_foreign_files_refused(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"x": torch.ones(3)})
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]     # no temp file left behind
    path.write_bytes(path.read_bytes()[:20])                      # torn file
    with pytest.raises(CheckpointError):
        load_checkpoint(path)
    torch.save({"x": torch.ones(1)}, path)                        # a torch file, not ours
    with pytest.raises(CheckpointError, match="format marker"):
        load_checkpoint(path)


class Evil:
    def __reduce__(self):
        return (open, ("/tmp/gtmbmf_evil_marker", "w"))


def test_checkpoint_never_unpickles_code(tmp_path):
    import os
    marker = "/tmp/gtmbmf_evil_marker"
    if os.path.exists(marker):
        os.remove(marker)
    path = tmp_path / "evil.pt"
    torch.save({"format": "gtmbmf_ros-checkpoint-v1", "x": Evil()}, path,
               pickle_module=pickle)
    with pytest.raises(CheckpointError):
        load_checkpoint(path)
    assert not os.path.exists(marker)


def test_live_param_changes_apply_to_optimisers_and_next_update():
    a = make_agent()
    a.set_param("actor_lr", 0.005)
    assert a.opt_actor.param_groups[0]["lr"] == 0.005
    a.set_param("batch_size", 16)
    drive(a, 50)
    with pytest.raises(ValueError, match="below the minimum"):
        a.set_param("batch_size", 0)
    assert a.cfg.learn.batch_size == 16


def test_plan_sampling_config_reaches_the_planner_and_is_live():
    cfg = small_cfg()
    cfg.planner.plan_sampling, cfg.planner.plan_noise = "policy", 0.0
    agent = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, 0)
    agent.schedule.set(stage=2, horizon=3)
    s = torch.randn(16, 3)
    with torch.no_grad():
        assert torch.allclose(agent.plan(s).action, agent.actor(s))   # noise 0: mu itself
        agent.set_param("plan_sampling", "uniform")                     # paper's planner
        assert not torch.allclose(agent.plan(s).action, agent.actor(s))
    with pytest.raises(ValueError):
        agent.set_param("plan_sampling", "cem")


def test_buffer_normaliser_stats_are_exact_over_everything_added_even_past_capacity():
    """The statistics are counted lazily; rows overwritten before any read still count, and a
    checkpoint round trip keeps them."""
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(2, 1, 7)
    rows = [(rng.normal(size=2), rng.normal(size=1), float(rng.normal()), rng.normal(size=2))
            for _ in range(30)]
    for i, (o, a, r, n) in enumerate(rows):
        buf.add(o, a, r, n, False, False)
        if i == 3:
            buf.in_stats.mean_std()          # one read part-way, then 26 adds unread
    f32 = lambda x: np.asarray(x, np.float32).astype(np.float64)   # noqa: E731 (stored as float32)
    x = np.array([np.concatenate([f32(o), f32(a)]) for o, a, _, _ in rows])
    d = np.array([f32(n) - f32(o) for o, _, _, n in rows])
    rw = np.array([[f32(r)] for _, _, r, _ in rows])
    for name, ref in (("in_stats", x), ("delta_stats", d), ("reward_stats", rw)):
        mean, std = getattr(buf, name).mean_std()
        assert getattr(buf, name).n == 30
        np.testing.assert_allclose(mean.numpy(), ref.mean(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(std.numpy(), ref.std(0), rtol=1e-5, atol=1e-6)
    other = ReplayBuffer(2, 1, 7)
    other.load_state_dict(buf.state_dict())
    assert other.delta_stats.n == 30
    np.testing.assert_allclose(other.delta_stats.mean_std()[0], buf.delta_stats.mean_std()[0])


def test_twin_critic_targets_bootstrap_from_the_smaller_head():
    from gtmbmf_ros.core import ddpg
    from gtmbmf_ros.core.networks import Actor, Critic
    from gtmbmf_ros.core.replay_buffer import Batch
    torch.manual_seed(0)
    critic = Critic(3, 1, [16], twin=True)
    s, a = torch.randn(64, 3), torch.rand(64, 1) * 2 - 1
    q1, q2 = critic.heads(s, a)
    assert not torch.allclose(q1, q2)                       # two independent heads
    assert torch.equal(critic(s, a), q1)                    # the actor ascends head 1
    assert torch.equal(critic.value(s, a), torch.minimum(q1, q2))
    single = Critic(3, 1, [16])
    assert torch.equal(single.value(s, a), single(s, a)) and len(single.heads(s, a)) == 1
    actor = Actor(3, 1, [16], [-1.0], [1.0])
    batch = Batch(obs=s, action=a, reward=torch.ones(64), next_obs=s,
                  terminated=torch.zeros(64))
    want = 1.0 + 0.9 * critic.value(s, actor(s))
    assert torch.allclose(ddpg.td_target(batch, actor, critic, 0.9), want)
    # a critic step lowers both heads' errors
    opt = torch.optim.Adam(critic.parameters(), lr=1e-2)
    target = torch.zeros(64)
    before = [float((q - target).pow(2).mean().detach()) for q in critic.heads(s, a)]
    for _ in range(20):
        ddpg.critic_step(critic, opt, Batch(s, a, target, s, target), target)
    after = [float((q - target).pow(2).mean().detach()) for q in critic.heads(s, a)]
    assert all(x < 0.5 * y for x, y in zip(after, before)), (before, after)


def test_target_smoothing_noise_is_clipped_and_stays_in_the_action_box():
    from gtmbmf_ros.core import ddpg
    from gtmbmf_ros.core.networks import Actor
    torch.manual_seed(0)
    actor = Actor(3, 2, [16], [-2.0, 0.0], [2.0, 1.0])
    s = torch.randn(5000, 3)
    mu = actor(s).detach()
    assert torch.equal(ddpg.smoothed_action(actor, s, 0.0), mu)
    a = ddpg.smoothed_action(actor, s, 0.2)
    half = torch.tensor([2.0, 0.5])
    assert ((a - mu).abs() <= 0.5 * half + 1e-6).all()      # clipped at 2.5 x 0.2
    assert (a >= torch.tensor([-2.0, 0.0])).all() and (a <= torch.tensor([2.0, 1.0])).all()
    inside = ((mu - torch.tensor([-2.0, 0.0])) > 0.5 * half).all(1) & \
             ((torch.tensor([2.0, 1.0]) - mu) > 0.5 * half).all(1)
    std = ((a - mu)[inside] / half).std(0)                   # away from the edges: std ~0.2
    assert ((std > 0.15) & (std < 0.2)).all(), std           # (clipping trims it a little)


def test_policy_delay_updates_actor_and_targets_every_nth_critic_step():
    torch.manual_seed(0)
    cfg = small_cfg(policy_delay=3, twin_critic=True, target_noise=0.2)
    cfg.schedule.algo = "ddpg"
    agent = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, 0)
    drive(agent, 40)                              # fills past learning_starts
    changed = []
    for _ in range(6):
        before = [p.clone() for p in agent.actor.parameters()]
        target_before = [p.clone() for p in agent.critic_t.parameters()]
        agent.observe(np.zeros(3, np.float32), np.zeros(1, np.float32), 0.0,
                      np.zeros(3, np.float32), False, False)
        losses = agent.update()
        moved = any(not torch.equal(a, b) for a, b in zip(before, agent.actor.parameters()))
        t_moved = any(not torch.equal(a, b)
                      for a, b in zip(target_before, agent.critic_t.parameters()))
        assert moved == t_moved == ("actor_loss" in losses)
        changed.append(moved)
    assert sum(changed) == 2 and changed.index(True) in (0, 1, 2)
    n = agent.critic_steps
    assert changed == [(n - 6 + i + 1) % 3 == 0 for i in range(6)]


def test_planner_terminal_value_uses_the_smaller_twin_head():
    from gtmbmf_ros.core.networks import Actor, Critic, StateValue
    from gtmbmf_ros.core.planner import sample_sequences, score_sequences
    torch.manual_seed(0)
    model, actor = WorldModel(3, 1, [16]), Actor(3, 1, [16], [-1.0], [1.0])
    critic = Critic(3, 1, [16], twin=True)
    with torch.no_grad():
        critic.net2[-1].bias.fill_(-1000.0)        # head 2 is far below head 1 everywhere
    s = torch.randn(4, 3)
    seqs = sample_sequences(4, 8, 2, torch.tensor([-1.0]), torch.tensor([1.0]))
    diff = (score_sequences(s, seqs, model, 0.9, StateValue(actor, critic))
            - score_sequences(s, seqs, model, 0.9, None))
    assert (diff < -0.81 * 900).all()               # gamma^H x (about -1000)


def test_critic_layer_norm_reaches_the_critic_and_its_target_and_round_trips(tmp_path):
    """Off (the default) the critic is the same modules as before the knob, so a seed gives
    the same run; on, every hidden layer of both heads and of the target is normalised, and
    the run is seeded and resumable like any other."""
    def agent(layer_norm, seed=0):
        cfg = small_cfg(twin_critic=True)
        cfg.model.critic_layer_norm = layer_norm
        torch.manual_seed(seed)
        return Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, seed)

    def norms(net):
        return sum(isinstance(m, torch.nn.LayerNorm) for m in net.modules())

    plain, normed = agent(False), agent(True)
    assert norms(plain.critic) == norms(plain.critic_t) == 0
    assert [type(m) for m in plain.critic.net] == [torch.nn.Linear, torch.nn.ReLU] * 2 + \
        [torch.nn.Linear]
    assert norms(normed.critic) == norms(normed.critic_t) == 4    # 2 hidden layers x 2 heads
    assert norms(normed.actor) == 0
    x1, x2 = drive(normed, 150), drive(agent(True), 150)
    assert np.array_equal(np.array(x1), np.array(x2)) and normed.schedule.stage >= 2
    save_checkpoint(tmp_path / "c.pt", {"agent": normed.state_dict()})
    back = agent(True, seed=5)
    back.load_state_dict(load_checkpoint(tmp_path / "c.pt")["agent"])
    s, a = torch.randn(10, 3), torch.ones(10, 1)
    assert torch.equal(back.critic.value(s, a), normed.critic.value(s, a))
    assert not torch.equal(agent(False).critic.value(s, a), normed.critic.value(s, a))
