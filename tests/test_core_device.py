"""The ``device`` setting on a CPU-only machine: resolution, refusal, cross-device checkpoints,
host-side actor weights, and no tensor created off the agent's device."""
import io

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import trainer as trainer_mod
from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.checkpoint import load_checkpoint, save_checkpoint
from gtmbmf_ros.core.config import Config, load_config
from gtmbmf_ros.core.device import resolve_device
from gtmbmf_ros.core.replay_buffer import to_device

LOW, HIGH = np.array([-1.0], np.float32), np.array([1.0], np.float32)


def small_cfg(**schedule) -> Config:
    cfg = Config()
    cfg.model.actor_hidden = cfg.model.critic_hidden = [16]
    cfg.model.model_hidden = [16]
    cfg.learn.batch_size, cfg.learn.learning_starts, cfg.learn.random_steps = 16, 16, 20
    cfg.planner.num_samples = 8
    cfg.schedule.pretrain_episodes, cfg.schedule.horizon, cfg.schedule.reduce_every = 1, 2, 1
    for k, v in schedule.items():
        setattr(cfg.schedule, k, v)
    return cfg


def drive(agent: Agent, steps: int, episode_len: int = 25, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    obs, actions = rng.normal(size=3).astype(np.float32), []
    for t in range(steps):
        a = agent.act(obs, explore=True)
        nxt = (0.9 * obs + 0.1 * a.repeat(3)).astype(np.float32)
        agent.observe(obs, a, float(-np.sum(obs ** 2)), nxt, t % 7 == 6,
                      (t + 1) % episode_len == 0)
        agent.update()
        actions.append(a)
        obs = nxt
        if (t + 1) % episode_len == 0:
            agent.end_episode()
            obs = rng.normal(size=3).astype(np.float32)
    return actions


@pytest.fixture
def no_cuda(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_names_resolve_and_malformed_ones_are_refused_by_the_config(no_cuda):
    assert resolve_device("auto") == resolve_device("cpu") == torch.device("cpu")
    for bad in ("gpu", "cuda:", "CUDA", "cuda:-1", "cpu:0x"):
        with pytest.raises(ValueError, match="is not auto, cpu, cuda or cuda:N"):
            load_config(None, {"device": bad})
        with pytest.raises(ValueError, match="is not auto, cpu, cuda or cuda:N"):
            resolve_device(bad)
    assert load_config(None, {"device": "cuda:1"}).trainer.device == "cuda:1"   # format only


def test_auto_picks_cuda_when_torch_sees_it_and_an_absent_index_is_refused(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("cuda:0") == torch.device("cuda:0")
    with pytest.raises(ValueError, match=r"has 1 CUDA device \(cuda:0 .. cuda:0\)"):
        resolve_device("cuda:3")


def test_cuda_without_cuda_is_refused_in_one_line(no_cuda, tmp_path, capsys):
    with pytest.raises(ValueError, match="CUDA is not available on this machine") as err:
        Agent(3, 1, LOW, HIGH, small_cfg(), 0, device="cuda")
    assert "\n" not in str(err.value)
    out = tmp_path / "run"
    code = trainer_mod.main(["--set", "device=cuda", "--set", "total_steps=10", "--out",
                             str(out), "--quiet"])
    err_text = capsys.readouterr().err
    assert code == 2 and err_text.count("\n") == 1 and "Traceback" not in err_text
    assert "device 'cuda': CUDA is not available" in err_text
    assert not out.exists(), "a refused start must write nothing"


def test_actor_state_is_a_host_copy():
    agent = Agent(3, 1, LOW, HIGH, small_cfg(), 0)
    state = agent.actor_state()
    assert state and all(v.device.type == "cpu" and v.dtype == torch.float32
                         for v in state.values())
    name, before = next(iter(agent.actor.state_dict().items()))
    state[name].add_(1.0)
    assert torch.equal(agent.actor.state_dict()[name], before)


def _save_claiming_cuda(path, payload, monkeypatch):
    """Write ``payload`` as torch.save on a CUDA machine would: every storage tagged cuda:0."""
    import torch.serialization as ser
    monkeypatch.setattr(ser, "location_tag", lambda storage: "cuda:0")
    save_checkpoint(path, payload)
    monkeypatch.undo()


def test_a_checkpoint_from_a_cuda_learner_loads_on_the_cpu(tmp_path, monkeypatch, no_cuda):
    a = Agent(3, 1, LOW, HIGH, small_cfg(), 0)
    drive(a, 60)
    state = a.state_dict()
    # as a CUDA agent saves it: Philox generator state, the CUDA RNG state beside the CPU's
    state["rng"] = {**state["rng"], "planner": torch.zeros(16, dtype=torch.uint8),
                    "planner_device": "cuda", "cuda": torch.zeros(16, dtype=torch.uint8)}
    path = tmp_path / "cuda.pt"
    _save_claiming_cuda(path, {"agent": state}, monkeypatch)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(RuntimeError, match="CUDA"):      # the file really holds CUDA storages
        torch.load(io.BytesIO(path.read_bytes()), weights_only=True)
    b = Agent(3, 1, LOW, HIGH, small_cfg(), 7)
    b.load_state_dict(load_checkpoint(path)["agent"])    # map_location maps them to the CPU
    s = torch.randn(5, 3)
    assert torch.equal(a.actor(s), b.actor(s))
    assert torch.equal(a.critic(s, torch.ones(5, 1)), b.critic(s, torch.ones(5, 1)))
    assert b.schedule.state == a.schedule.state and b.env_steps == a.env_steps
    assert b.opt_critic.state_dict()["state"][0]["exp_avg"].device.type == "cpu"
    drive(b, 30)                                         # and it trains on from there


def test_a_cpu_checkpoint_restores_the_planner_stream_exactly(tmp_path):
    a = Agent(3, 1, LOW, HIGH, small_cfg(), 0)
    drive(a, 40)
    save_checkpoint(tmp_path / "c.pt", {"agent": a.state_dict()})
    b = Agent(3, 1, LOW, HIGH, small_cfg(), 5)
    b.load_state_dict(load_checkpoint(tmp_path / "c.pt")["agent"])
    assert torch.equal(a.gen.get_state(), b.gen.get_state())


def test_packed_transfer_keeps_every_field():
    rng = np.random.default_rng(0)
    arrays = (rng.normal(size=(4, 3)).astype(np.float32), rng.normal(size=4).astype(np.float32),
              rng.normal(size=(4, 1)).astype(np.float32))
    out = to_device(arrays, "cpu")
    assert all(np.array_equal(t.numpy(), a) and t.is_contiguous() for t, a in zip(out, arrays))


@pytest.mark.parametrize("algo,extra", [
    ("gtmbmf", {}), ("mpc", {}), ("mve", {}), ("gtmbmf", {"plan_sampling": "mixed"}),
    ("gtmbmf", {"include_policy": True, "termination_head": True, "twin_critic": True,
                "target_noise": 0.2}),
    # config/pendulum_sac.yaml's paths: SAC's learner, the blend into stage 3, cheap labels
    ("gtmbmf", {"learner": "sac", "twin_critic": True, "blend_horizon": 3, "plan_every": 2,
                "label_memory": 2, "plan_precision": "fast"}),
    ("gtmbmf", {"blend_horizon": 3, "q_filter": True, "critic_layer_norm": True}),
    ("gtmbmf", {"plan_precision": "bf16", "plan_rescore": 2}),
    ("gtmbmf", {"planner": "cem", "plan_iterations": 2}),
    ("gtmbmf", {"planner": "mppi", "plan_iterations": 2}),
    ("ddpg", {"learner": "sac"}),
])
def test_no_tensor_is_made_off_the_agents_device(algo, extra):
    """With torch's default device set to ``meta``, any tensor created without naming the
    agent's device is a meta tensor and fails as soon as it meets a real one: the same code
    on a CUDA agent would have put it on the CPU."""
    cfg = small_cfg(algo=algo)
    for name, value in extra.items():
        cfg.set_flat(name, value)
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 30)                  # optimiser state exists, imitation (or MPC) under way
    with torch.device("meta"):        # on through the rest of imitation into stage 3
        actions = drive(agent, 70, seed=1)
    assert all(np.isfinite(a).all() for a in actions)
    assert agent.schedule.stage == (2 if algo == "mpc" else 3)
