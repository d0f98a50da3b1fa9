"""Q-learning building block and the flat agent."""

import numpy as np
import torch

from hrl_agent.learn.config import QLearnerConfig
from hrl_agent.learn.dqn import DQNAgent, QLearner
from hrl_agent.learn.replay import Batch

torch.set_num_threads(1)  # tiny networks: threads only add synchronisation

CONFIG = QLearnerConfig(hidden_sizes=(16,), learning_rate=1e-2, gamma=0.5, batch_size=4,
                        target_update=3, buffer_size=50, learning_starts=8)


def learner(seed=0):
    return QLearner(CONFIG, 4, 3, torch.Generator().manual_seed(seed))


def batch(terminated):
    obs = np.array([[1, 0, 0, 1]] * 4, np.uint8)
    return Batch(obs, np.array([0, 1, 2, 0], np.uint8), np.zeros(4, np.uint8),
                 np.array([1.0, -1.0, 0.5, 2.0], np.float32), obs[::-1].copy(),
                 np.array(terminated, np.bool_))


def test_td_target_bootstraps_unless_terminated():
    q = learner()
    data = batch([True, False, True, False])
    with torch.no_grad():
        next_q = q.target(torch.from_numpy(data.next_obs).float()).max(1).values
        online = q.online(torch.from_numpy(data.obs).float())
    target = torch.from_numpy(data.reward) + 0.5 * torch.tensor([0., 1., 0., 1.]) * next_q
    chosen = online[torch.arange(4), torch.from_numpy(data.action).long()]
    expected = float(((chosen - target) ** 2).mean())
    assert abs(q.update(data) - expected) < 1e-5


def test_updates_reduce_the_loss_and_sync_target_every_n():
    q = learner()
    data = batch([True] * 4)
    first = q.update(data)
    assert not torch.equal(q.online[0].weight, q.target[0].weight)
    q.update(data)
    q.update(data)  # third update: hard copy
    assert torch.equal(q.online[0].weight, q.target[0].weight)
    for _ in range(200):
        last = q.update(data)
    assert last < first / 10


def test_margin_steps_put_the_wanted_outputs_ahead_by_the_margin_then_stop():
    q = learner()
    obs = np.array([[1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 1]], np.uint8)
    data = Batch(obs, np.zeros(3, np.uint8), np.zeros(3, np.uint8), np.zeros(3, np.float32),
                 obs, np.zeros(3, np.bool_))
    wanted = np.array([2, 0, 1])
    first = q.fit_margin(data, wanted, 0.5)
    assert first > 0
    for _ in range(300):
        last = q.fit_margin(data, wanted, 0.5)
    values = q.values_rows(obs)
    others = values.copy()
    others[np.arange(3), wanted] = -np.inf
    assert last == 0.0
    assert (values[np.arange(3), wanted] >= others.max(axis=1) + 0.5 - 1e-5).all()
    before = [p.detach().clone() for p in q.online.parameters()]
    updates = q.updates
    assert q.fit_margin(data, wanted, 0.5) == 0.0  # every row ahead: no step at all
    assert q.updates == updates
    assert all(torch.equal(a, b) for a, b in zip(before, q.online.parameters()))


def test_same_seed_same_learner_and_state_round_trip():
    a, b = learner(3), learner(3)
    data = batch([False] * 4)
    for _ in range(5):
        assert a.update(data) == b.update(data)
    c = learner(9)
    c.load_state_dict(a.state_dict())
    assert a.update(data) == c.update(data)
    for p, r in zip(a.online.parameters(), c.online.parameters()):
        assert torch.equal(p, r)


def test_act_skips_the_network_when_exploring(monkeypatch):
    agent = DQNAgent(CONFIG, 4, 3, torch.Generator().manual_seed(0))
    calls = []
    monkeypatch.setattr(agent.q, 'greedy', lambda obs: calls.append(1) or 0)
    rng = np.random.default_rng(0)
    obs = torch.zeros(1, 4)
    actions = [agent.act(obs, 1.0, rng) for _ in range(50)]
    assert not calls and set(actions) <= {0, 1, 2} and len(set(actions)) > 1
    agent.act(obs, 0.0, rng)
    assert calls == [1]


def test_agent_waits_for_learning_starts():
    agent = DQNAgent(CONFIG, 4, 3, torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    for i in range(7):
        agent.store(np.ones(4), i % 3, 0.0, np.zeros(4), False)
        assert agent.update(rng) is None
    agent.store(np.ones(4), 0, 0.0, np.zeros(4), False)
    assert isinstance(agent.update(rng), float)
