"""The update's fast paths: target cache, written-out backprop, direct fused Adam step."""

import copy
import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import QLearnerConfig
from hrl_agent.learn.dqn import FusedAdamStep, QLearner, TargetMaxCache
from hrl_agent.learn.networks import grow_output, init_network, MLPBackprop, q_network
from hrl_agent.learn.replay import Batch, ReplayBuffer

torch.set_num_threads(1)

OBS, ACTIONS = 6, 4


def config(**changes):
    fields = {'hidden_sizes': (24, 12), 'learning_rate': 1e-2, 'gamma': 0.8, 'batch_size': 8,
              'target_update': 5, 'buffer_size': 100, 'learning_starts': 8}
    fields.update(changes)
    return QLearnerConfig(**fields)


def filled_buffer(seed=0, states=12, size=100):
    """Transitions between a few distinct observations, as in the small world."""
    rng = np.random.default_rng(seed)
    pool = rng.integers(0, 3, (states, OBS))
    buffer = ReplayBuffer(size, OBS)
    for _ in range(size):
        buffer.add(pool[rng.integers(states)], int(rng.integers(ACTIONS)),
                   float(rng.normal()), pool[rng.integers(states)], bool(rng.random() < 0.2))
    return buffer


def autograd_update(learner, batch):
    """The update as autograd computes it (the reference the fast paths must match)."""
    obs = torch.from_numpy(batch.obs).float()
    next_obs = torch.from_numpy(batch.next_obs).float()
    actions = torch.from_numpy(batch.action).long().unsqueeze(1)
    with torch.no_grad():
        next_q = learner.target(next_obs).max(dim=1).values
        target = torch.from_numpy(batch.reward) + learner.config.gamma * torch.from_numpy(
            ~batch.terminated).float() * next_q
    q = learner.online(obs).gather(1, actions).squeeze(1)
    loss_fn = nn.functional.mse_loss if learner.config.loss == 'mse' else \
        nn.functional.smooth_l1_loss
    loss = loss_fn(q, target)
    learner.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    learner.optimizer.step()
    learner.updates += 1
    if learner.updates % learner.config.target_update == 0:
        learner.sync_target()
    return loss.item()


def weights(learner):
    return [p.detach().clone() for net in (learner.online, learner.target)
            for p in net.parameters()]


def close(a, b, tol=1e-5):
    return all(torch.allclose(x, y, rtol=tol, atol=tol) for x, y in zip(a, b))


# --- written-out backprop ---------------------------------------------------------------
@pytest.mark.parametrize('hidden', [(16,), (24, 12), (40, 30, 20)])
@pytest.mark.parametrize('batch', [1, 8, 32])
def test_backprop_gives_the_autograd_gradients(hidden, batch):
    torch.manual_seed(0)
    net = q_network(OBS, hidden, ACTIONS)
    init_network(net, torch.Generator().manual_seed(1))
    x = torch.randint(0, 4, (batch, OBS)).float()
    grad_out = torch.randn(batch, ACTIONS)
    reference = net(x)
    (reference * grad_out).sum().backward()
    expected = [p.grad.clone() for p in net.parameters()]
    backprop = MLPBackprop(net)
    for _ in range(2):  # the second call reuses the buffers
        out = backprop.forward(x)
        assert torch.allclose(out, reference, rtol=1e-6, atol=1e-6)
        backprop.backward(grad_out)
        for param, grad in zip(net.parameters(), expected):
            assert torch.allclose(param.grad, grad, rtol=1e-5, atol=1e-6)
    assert not out.requires_grad


def test_backprop_follows_a_new_batch_size():
    net = q_network(OBS, (10,), ACTIONS)
    backprop = MLPBackprop(net)
    for batch in (4, 9, 4):
        x = torch.rand(batch, OBS)
        assert backprop.forward(x).shape == (batch, ACTIONS)
        backprop.backward(torch.ones(batch, ACTIONS))
        assert torch.allclose(net[-1].bias.grad, torch.full((ACTIONS,), float(batch)))


@pytest.mark.parametrize('loss', ['mse', 'huber'])
def test_updates_follow_the_autograd_updates(loss):
    fast = QLearner(config(loss=loss), OBS, ACTIONS, torch.Generator().manual_seed(3))
    slow = copy.deepcopy(fast)
    rng = np.random.default_rng(0)
    buffer = filled_buffer()
    for _ in range(12):  # two target syncs
        batch = buffer.sample(8, rng)
        assert fast.update(batch) == pytest.approx(autograd_update(slow, batch), rel=1e-5,
                                                   abs=1e-6)
        assert close(weights(fast), weights(slow))
    assert fast.updates == slow.updates == 12


# --- target cache ----------------------------------------------------------------------
def test_cache_gives_the_uncached_maxima_and_computes_each_observation_once():
    learner = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(0))
    cache = TargetMaxCache(OBS)
    rng = np.random.default_rng(1)
    buffer = filled_buffer(states=10)
    for _ in range(20):
        batch = buffer.sample(16, rng)
        got = cache.lookup(learner.target, batch.next_obs)
        with torch.no_grad():
            want = learner.target(torch.from_numpy(batch.next_obs).float()).max(1).values
        assert got.dtype == torch.float32 and torch.allclose(got, want, rtol=1e-6, atol=1e-6)
    distinct = len({row.tobytes() for row in buffer.next_obs})
    assert len(cache) == cache.computed <= distinct
    assert cache.lookups == 20 * 16 and cache.passes <= cache.computed


def test_td_targets_match_the_uncached_formula():
    learner = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(0))
    batch = filled_buffer().sample(32, np.random.default_rng(2))
    with torch.no_grad():
        next_q = learner.target(torch.from_numpy(batch.next_obs).float()).max(1).values
    want = torch.from_numpy(batch.reward) + 0.8 * torch.from_numpy(
        ~batch.terminated).float() * next_q
    for _ in range(2):  # filled by the first call, served by the second
        assert torch.allclose(learner.td_target(batch), want, rtol=1e-6, atol=1e-6)
    assert learner.target_cache.passes == 1


def test_cache_is_emptied_at_every_target_sync():
    learner = QLearner(config(target_update=4), OBS, ACTIONS, torch.Generator().manual_seed(0))
    rng = np.random.default_rng(3)
    buffer = filled_buffer()
    for step in range(1, 9):
        learner.update(buffer.sample(8, rng))
        assert (len(learner.target_cache) == 0) == (step % 4 == 0)
    batch = buffer.sample(8, rng)
    with torch.no_grad():  # after the sync the values are the new target's
        want = learner.target(torch.from_numpy(batch.next_obs).float()).max(1).values
    assert torch.allclose(learner.target_cache.lookup(learner.target, batch.next_obs), want,
                          rtol=1e-6, atol=1e-6)
    learner.reinitialise(torch.Generator().manual_seed(5))
    assert len(learner.target_cache) == 0


def test_cache_round_trips_through_a_checkpoint_and_keeps_updates_identical(tmp_path):
    rng = np.random.default_rng(4)
    buffer = filled_buffer()
    first = QLearner(config(target_update=50), OBS, ACTIONS, torch.Generator().manual_seed(0))
    for _ in range(6):
        first.update(buffer.sample(8, rng))
    assert len(first.target_cache) > 0
    path = checkpoint.save(tmp_path / 'q.pt', 'dqn', {'q': first.state_dict()})
    second = QLearner(config(target_update=50), OBS, ACTIONS, torch.Generator().manual_seed(9))
    second.load_state_dict(checkpoint.load(path, 'dqn')['q'])
    a, b = first.target_cache.state_dict(), second.target_cache.state_dict()
    assert np.array_equal(a['obs'], b['obs']) and np.array_equal(a['max_q'], b['max_q'])
    for _ in range(10):
        batch = buffer.sample(8, rng)
        assert first.update(batch) == second.update(batch)
    assert all(torch.equal(x, y) for x, y in zip(weights(first), weights(second)))


def test_state_without_a_cache_loads_with_an_empty_one_and_bad_caches_are_refused():
    learner = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(0))
    learner.update(filled_buffer().sample(8, np.random.default_rng(0)))
    state = learner.state_dict()
    other = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(1))
    other.update(filled_buffer(seed=1).sample(8, np.random.default_rng(1)))
    old = dict(state)
    del old['target_cache']
    other.load_state_dict(old)
    assert len(other.target_cache) == 0
    bad = dict(state, target_cache={'obs': np.zeros((2, OBS + 1), np.uint8),
                                    'max_q': np.zeros(2, np.float32)})
    with pytest.raises(ValueError, match='target cache'):
        other.load_state_dict(bad)
    twice = np.zeros((2, OBS), np.uint8)
    with pytest.raises(ValueError, match='repeat'):
        other.load_state_dict(dict(state, target_cache={'obs': twice,
                                                        'max_q': np.zeros(2, np.float32)}))


def test_cache_keys_are_whole_observations():
    cache = TargetMaxCache(3)
    net = nn.Linear(3, 2)
    rows = np.array([[1, 2, 3], [1, 2, 4], [1, 2, 3], [3, 2, 1]], np.uint8)
    values = cache.lookup(net, rows)
    assert len(cache) == 3 and cache.computed == 3 and values[0] == values[2]
    with torch.no_grad():
        assert torch.allclose(values, net(torch.from_numpy(rows).float()).max(1).values)


# --- direct fused Adam step ------------------------------------------------------------
def test_direct_adam_step_is_the_optimizer_step_bit_for_bit():
    torch.manual_seed(0)
    net = q_network(OBS, (20, 10), ACTIONS)
    twin = copy.deepcopy(net)
    adam = torch.optim.Adam(net.parameters(), lr=1e-2, fused=True)
    twin_adam = torch.optim.Adam(twin.parameters(), lr=1e-2, fused=True)
    step = FusedAdamStep()
    for p, q in zip(net.parameters(), twin.parameters()):
        p.grad, q.grad = torch.empty_like(p), torch.empty_like(q)
    for i in range(6):
        for p, q in zip(net.parameters(), twin.parameters()):
            g = torch.randn_like(p)
            p.grad.copy_(g)
            q.grad.copy_(g)
        step.step(adam)
        twin_adam.step()
        if i == 3:  # a loaded state: same tensors replaced, the step rebinds
            adam.load_state_dict(copy.deepcopy(adam.state_dict()))
            step.reset()
        assert all(torch.equal(p, q) for p, q in zip(net.parameters(), twin.parameters()))
    assert step._bound is not None
    assert all(torch.equal(adam.state[p]['exp_avg'], twin_adam.state[q]['exp_avg'])
               for p, q in zip(net.parameters(), twin.parameters()))


def test_direct_adam_step_falls_back_for_other_settings_and_new_grads():
    net = q_network(OBS, (8,), ACTIONS)
    for p in net.parameters():
        p.grad = torch.ones_like(p)
    amsgrad = torch.optim.Adam(net.parameters(), lr=1e-2, fused=True, amsgrad=True)
    step = FusedAdamStep()
    step.step(amsgrad)
    step.step(amsgrad)
    assert step._bound is None and int(amsgrad.state[net[0].weight]['step']) == 2
    plain = torch.optim.Adam(net.parameters(), lr=1e-2, fused=True)
    step.step(plain)
    assert step._bound is not None
    net[0].weight.grad = torch.zeros_like(net[0].weight)  # a new gradient tensor
    before = net[0].weight.detach().clone()
    step.step(plain)
    assert int(plain.state[net[0].weight]['step']) == 2
    assert step._bound[2][1][0] is net[0].weight.grad
    assert not torch.equal(before, net[0].weight)  # the moment still moves it


def test_one_adam_call_over_several_optimisers_is_each_ones_step_bit_for_bit():
    torch.manual_seed(1)
    nets = [q_network(OBS, (20, 10), ACTIONS) for _ in range(3)]
    twins = [copy.deepcopy(net) for net in nets]
    lrs = (1e-2, 1e-2, 3e-3)  # two share a call, the third has its own
    adams = [torch.optim.Adam(n.parameters(), lr=lr, fused=True) for n, lr in zip(nets, lrs)]
    twin_adams = [torch.optim.Adam(n.parameters(), lr=lr, fused=True)
                  for n, lr in zip(twins, lrs)]
    steps = [FusedAdamStep() for _ in nets]
    for net, twin in zip(nets, twins):
        for p, q in zip(net.parameters(), twin.parameters()):
            p.grad, q.grad = torch.empty_like(p), torch.empty_like(q)
    for i in range(5):
        for net, twin in zip(nets, twins):
            for p, q in zip(net.parameters(), twin.parameters()):
                g = torch.randn_like(p)
                p.grad.copy_(g)
                q.grad.copy_(g)
        # the first round binds (each optimiser's own step); the third skips the last one
        pairs = list(zip(steps, adams))[:2 if i == 2 else 3]
        FusedAdamStep.step_all(pairs)
        for adam in twin_adams[:len(pairs)]:
            adam.step()
        for net, twin in zip(nets, twins):
            assert all(torch.equal(p, q) for p, q in zip(net.parameters(), twin.parameters()))
    assert all(step._bound is not None for step in steps)
    assert int(adams[2].state[nets[2][0].weight]['step']) == 4


def test_an_update_asks_its_prior_once_for_both_observations():
    learner, twin = (QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(0))
                     for _ in range(2))
    table = np.random.default_rng(3).normal(size=(256, ACTIONS))
    calls = []

    def prior(rows):  # a fixed value per first byte of the observation
        calls.append(len(rows))
        return table[rows[:, 0]]
    learner.prior = twin.prior = prior
    batch = filled_buffer().gather(np.arange(16))
    learner.update(batch)
    assert calls == [32]  # obs and next obs in one call
    target = twin.td_target(batch)  # the two calls an update made before
    q, actions, _ = twin.forward(batch, target)
    twin.backward(q, actions, target)
    twin.adam_step.step(twin.optimizer)
    assert calls == [32, 16, 16]
    assert all(torch.equal(a, b) for a, b in zip(weights(learner), weights(twin)))


@pytest.mark.parametrize('switches', [
    {}, {'sparse_first_layer': True, 'input_encoding': 'one_hot_cell'}])
def test_a_deep_copied_learner_updates_as_the_original_does(switches):
    learner = QLearner(config(**switches), 29 if switches else OBS, ACTIONS,
                       torch.Generator().manual_seed(0))
    buffer = kitchen_buffer() if switches else filled_buffer()
    learner.update(buffer.gather(np.arange(8)))  # state, moments and cached views in use
    twin = copy.deepcopy(learner)
    assert twin.backprop.net is twin.online
    for start in range(8, 40, 8):
        batch = buffer.gather(np.arange(start, start + 8))
        assert learner.update(batch) == twin.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(weights(learner), weights(twin)))
    assert not any(a.data_ptr() == b.data_ptr() for a, b in
                   zip(learner.online.parameters(), twin.online.parameters()))


def test_terminal_rows_do_not_bootstrap():
    learner = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(0))
    obs = np.arange(8 * OBS, dtype=np.uint8).reshape(8, OBS)
    rewards = np.linspace(-1, 1, 8).astype(np.float32)
    batch = Batch(obs, np.zeros(8, np.uint8), np.zeros(8, np.uint8), rewards, obs[::-1].copy(),
                  np.ones(8, np.bool_))
    assert torch.equal(learner.td_target(batch), torch.from_numpy(rewards))


def test_one_observation_forward_and_greedy_follow_the_network():
    learner = QLearner(config(), OBS, ACTIONS, torch.Generator().manual_seed(7))
    rng = np.random.default_rng(5)
    for _ in range(20):
        obs = torch.from_numpy(rng.integers(0, 4, (1, OBS)).astype(np.float32))
        with torch.no_grad():
            want = learner.online(obs)[0]
        got = learner.backprop.forward_one(obs)
        assert got.shape == (ACTIONS,) and torch.allclose(got, want, rtol=1e-6, atol=1e-6)
        assert learner.greedy(obs) == int(want.argmax())


# --- sparse first layer, flag tables ------------------------------------------------------
def kitchen_buffer(seed=0, states=30, size=200):
    """Transitions between observations shaped like the kitchen's: x, y in 0..19, 27 bits."""
    rng = np.random.default_rng(seed)
    pool = rng.integers(0, 2, (states, 29)).astype(np.uint8)
    pool[:, :2] = rng.integers(0, 20, (states, 2))
    buffer = ReplayBuffer(size, 29)
    for _ in range(size):
        buffer.add(pool[rng.integers(states)], int(rng.integers(ACTIONS)),
                   float(rng.normal()), pool[rng.integers(states)], bool(rng.random() < 0.2))
    return buffer


@pytest.mark.parametrize('switches', [{}, {'count_optimism': True, 'mask_self_loops': True,
                                           'double_q': True}])
def test_sparse_first_layer_updates_follow_the_dense_ones(switches):
    cells = config(input_encoding='one_hot_cell', **switches)
    dense = QLearner(cells, 29, ACTIONS, torch.Generator().manual_seed(3))
    sparse = QLearner(dataclasses.replace(cells, sparse_first_layer=True), 29, ACTIONS,
                      torch.Generator().manual_seed(3))
    rng = np.random.default_rng(1)
    buffer = kitchen_buffer()
    for learner in (dense, sparse):
        for i in range(0, 40, 3):
            learner.mark_tried(buffer.obs[i], int(buffer.action[i]))
            learner.mark_self_loop(buffer.obs[i + 1], int(buffer.action[i + 1]))
    assert close(weights(dense), weights(sparse), 0)
    for _ in range(12):  # two target syncs
        batch = buffer.sample(8, rng)
        assert sparse.update(batch) == pytest.approx(dense.update(batch), rel=1e-4, abs=1e-5)
        assert close(weights(dense), weights(sparse))
    obs = torch.from_numpy(buffer.obs[:1]).float()
    assert torch.allclose(sparse.values_one(obs), dense.values_one(obs), atol=1e-5)


def test_flag_tables_answer_as_the_dicts_they_replaced():
    learner = QLearner(config(count_optimism=True, mask_untried=True, mask_self_loops=True),
                       OBS, ACTIONS, torch.Generator().manual_seed(0))
    rng = np.random.default_rng(2)
    pool = rng.integers(0, 3, (90, OBS)).astype(np.uint8)  # past the tables' first 64 rows
    tried, loops = {}, {}
    for _ in range(300):
        obs, action = pool[rng.integers(80)], int(rng.integers(ACTIONS))
        table, mark = (tried, learner.mark_tried) if rng.random() < 0.7 else \
            (loops, learner.mark_self_loop)
        table.setdefault(obs.tobytes(), np.zeros(ACTIONS, np.bool_))[action] = True
        mark(obs, action)
    nothing = np.zeros(ACTIONS, np.bool_)
    want_tried = np.array([tried.get(row.tobytes(), nothing) for row in pool])
    want_loops = np.array([loops.get(row.tobytes(), nothing) for row in pool])
    want = np.where(want_tried.any(axis=1, keepdims=True), want_tried, True) & ~want_loops
    want[~want.any(axis=1)] = True
    np.testing.assert_array_equal(learner.untried(pool), ~want_tried)
    np.testing.assert_array_equal(learner.loops(pool), want_loops)
    np.testing.assert_array_equal(learner.allowed(pool), want)
    state = learner.state_dict()
    for name, table in (('tried', tried), ('self_loops', loops)):
        keys = sorted(table)
        np.testing.assert_array_equal(state[name]['keys'],
                                      np.frombuffer(b''.join(keys), np.uint8).reshape(-1, OBS))
        np.testing.assert_array_equal(state[name]['actions'], np.array([table[k] for k in keys]))
    restored = QLearner(learner.config, OBS, ACTIONS, torch.Generator().manual_seed(1))
    restored.load_state_dict(state)
    np.testing.assert_array_equal(restored.allowed(pool), want)
    restored.replace_online(grow_output(restored.online, 1, torch.Generator().manual_seed(2)))
    np.testing.assert_array_equal(restored.untried(pool)[:, :ACTIONS], ~want_tried)
    assert restored.untried(pool)[:, ACTIONS].all() and not restored.loops(pool)[:, -1].any()
