"""The known transition graph (graph_bound): exact values, order-free, kept in checkpoints."""

from config_helpers import changed_set
import numpy as np
import pytest

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import QLearnerConfig
from hrl_agent.learn.graph import TransitionGraph
from hrl_agent.learn.replay import ReplayBuffer
from hrl_agent.learn.trainers import build_trainer

GAMMA = 0.9


def state(i: int) -> np.ndarray:
    return np.array([i, 0, 1], np.uint8)


def random_edges(seed: int, states: int = 30, edges: int = 120) -> list:
    """A random deterministic graph: rewards the world's (at most 0), some +100 ends."""
    rng = np.random.default_rng(seed)
    chosen = {}
    while len(chosen) < edges:
        s, a = int(rng.integers(states)), int(rng.integers(29))
        if (s, a) in chosen:
            continue
        if rng.random() < 0.05:
            chosen[s, a] = (100.0, s, True)
        else:
            chosen[s, a] = (float(rng.choice([0.0, -0.1, -3.0])), int(rng.integers(states)),
                            False)
    return [(s, a, r, n, t) for (s, a), (r, n, t) in chosen.items()]


def value_iteration(edges, gamma: float) -> dict:
    """V(s) = max over edges of r (an end) or r + gamma V(s'), from -inf, to convergence.

    Rewards as a buffer keeps them (float32).
    """
    value = {}
    for _ in range(10000):
        new = {}
        for s, _, r, n, t in edges:
            r = float(np.float32(r))
            candidate = r if t else r + gamma * value.get(n, -np.inf)
            if candidate > new.get(s, -np.inf):
                new[s] = candidate
        if new == value:
            return value
        value = new
    raise AssertionError('value iteration did not converge')


def graph_of(edges, gamma=GAMMA) -> TransitionGraph:
    graph = TransitionGraph(gamma)
    for s, a, r, n, t in edges:
        graph.add(state(s), a, r, state(n), t)
    return graph


@pytest.mark.parametrize('seed', range(8))
def test_graph_values_are_the_known_graphs_optimal_returns_in_any_order(seed):
    edges = random_edges(seed)
    expected = {state(s).tobytes(): v for s, v in value_iteration(edges, GAMMA).items()
                if v > -np.inf}
    forward = graph_of(edges)
    backward = graph_of(edges[::-1])
    assert forward.value.keys() == expected.keys()
    for key, v in expected.items():
        assert forward.value[key] == pytest.approx(v, abs=1e-9)
    assert forward.value == backward.value  # the same floats, whatever the order


def test_a_step_of_one_episode_gets_the_return_of_a_way_another_found():
    # episode 1 wanders 0 -> 1 -> 2 and is cut; episode 2 goes 5 -> 2 -> 3 -> goal
    graph = graph_of([(0, 4, -0.1, 1, False), (1, 4, -0.1, 2, False)])
    assert graph.value == {}
    graph = graph_of([(0, 4, -0.1, 1, False), (1, 4, -0.1, 2, False),
                      (5, 4, -0.1, 2, False), (2, 7, 0.0, 3, False), (3, 9, 100.0, 3, True)])
    bounds = graph.bounds(np.array([-0.1, -0.1, 100.0], np.float32),
                          np.stack([state(1), state(9), state(3)]),
                          np.array([False, False, True]))
    v2 = 0.0 + GAMMA * 100.0
    assert bounds[0] == pytest.approx(-0.1 + GAMMA * (-0.1 + GAMMA * v2), rel=1e-6)
    assert bounds[1] == -np.inf  # state 9: no known way
    assert bounds[2] == 100.0


def test_a_shorter_way_found_later_raises_the_values_before_it():
    long_way = [(0, 1, -0.1, 1, False), (1, 1, 0.0, 2, False), (2, 1, -0.1, 3, False),
                (3, 1, 100.0, 3, True)]
    graph = graph_of(long_way)
    before = graph.value[state(0).tobytes()]
    graph.add(state(0), 2, -0.1, state(3), False)  # a shortcut
    assert graph.value[state(0).tobytes()] == pytest.approx(-0.1 + GAMMA * 100.0)
    assert graph.value[state(0).tobytes()] > before
    graph.add(state(0), 2, -0.1, state(3), False)  # a known transition changes nothing
    assert len(graph) == 5


def test_far_from_the_goal_a_costless_cycle_holds_the_values_and_the_way_is_the_fewest_steps():
    # 60 moves to the goal (worth less than 0 at gamma 0.9), and from the start a costless
    # pair of steps out and back, as open_door then close_door
    edges = [(i, 1, -0.1, i + 1, False) for i in range(59)] + [(59, 2, 100.0, 59, True)]
    edges += [(0, 5, 0.0, 100, False), (100, 6, 0.0, 0, False), (0, 7, -0.1, 101, False),
              (101, 1, -0.1, 10, False)]  # and a shortcut past the first moves
    graph = graph_of(edges)
    start = state(0).tobytes()
    assert value_iteration(edges, GAMMA)[0] > -1e-300  # the cycle's, near 0
    assert graph.value[start] == pytest.approx(value_iteration(edges, GAMMA)[0], abs=1e-300)
    assert graph.best_way(state(0)) == [7, 1] + [1] * 49 + [2]  # 52 steps, not round the cycle
    assert graph.best_way(state(40)) == [1] * 19 + [2]  # near the goal the values lead there
    assert graph.best_way(state(100)) == [6, 7, 1] + [1] * 49 + [2]


def checkpoint_round_trip(state: dict, folder) -> dict:
    """``state`` written to a replay checkpoint file and read back."""
    checkpoint.save(folder / 'r.pt', 'replay', {'replay': state})
    return checkpoint.load(folder / 'r.pt', 'replay')['replay']


def test_a_buffer_with_a_graph_raises_sampled_bounds_and_keeps_it_in_its_state(tmp_path):
    buffer = ReplayBuffer(3, 3, graph_gamma=GAMMA)  # smaller than the graph: the ring drops
    for s, a, r, n, t in [(0, 4, -0.1, 1, False), (1, 4, -0.1, 2, False),
                          (2, 7, 0.0, 3, False), (3, 9, 100.0, 3, True),
                          (6, 4, -0.1, 0, False)]:
        buffer.add(state(s), a, r, state(n), t)
    assert len(buffer) == 3 and len(buffer.graph) == 5
    batch = buffer.gather(np.arange(3))
    assert np.isfinite(batch.bound).all()  # every held step is on a known way
    assert (buffer.bound[:3] == -np.inf).all()  # the stored bounds are left as they were
    restored = ReplayBuffer(3, 3, graph_gamma=GAMMA)
    restored.load_state_dict(checkpoint_round_trip(buffer.state_dict(), tmp_path))
    assert restored.graph.value == buffer.graph.value and len(restored.graph) == 5
    assert np.array_equal(restored.gather(np.arange(3)).bound, batch.bound)
    plain = ReplayBuffer(3, 3)
    plain.load_state_dict(buffer.state_dict())
    assert plain.graph is None and (plain.gather(np.arange(3)).bound == -np.inf).all()


def test_a_state_without_a_graph_rebuilds_it_from_what_the_ring_holds():
    plain = ReplayBuffer(8, 3)
    for s, a, r, n, t in [(0, 4, -0.1, 1, False), (1, 9, 100.0, 1, True)]:
        plain.add(state(s), a, r, state(n), t)
    graphed = ReplayBuffer(8, 3, graph_gamma=GAMMA)
    graphed.load_state_dict(plain.state_dict())
    assert graphed.graph.value[state(0).tobytes()] == pytest.approx(-0.1 + GAMMA * 100.0)
    chunk = ReplayBuffer(8, 3, graph_gamma=GAMMA)
    chunk.extend(plain.recent(2))
    assert chunk.graph.value == graphed.graph.value


def test_graph_bound_needs_return_bound():
    with pytest.raises(ValueError, match='graph_bound'):
        QLearnerConfig(graph_bound=True)
    graphed = QLearnerConfig(gamma=0.95, return_bound=True, graph_bound=True)
    assert graphed.replay_graph_gamma == 0.95
    assert QLearnerConfig(return_bound=True).replay_graph_gamma is None


def small(base: str, agent: str):
    changes = {'hrl': {'collect_steps': 200, 'master_updates': 5, 'subpolicy_updates': 5,
                       'subpolicy': {'hidden_sizes': [32, 32], 'buffer_size': 5000},
                       'master': {'hidden_sizes': [16, 16], 'buffer_size': 2000}},
               'dqn': {'q': {'hidden_sizes': [32, 32], 'buffer_size': 5000}}}[agent]
    return changed_set(base, agent, changes)


@pytest.mark.parametrize('agent, base', [('hrl', 'hrl_fast_graph_bound'),
                                         ('dqn', 'dqn_main_graph_bound')])
def test_the_graph_sets_keep_graphs_and_resume_bit_identically(tmp_path, agent, base):
    config = small(base, agent)
    whole = build_trainer(agent, config, ['make_tea', 'clean_stove'], seed=2,
                          out_dir=tmp_path / 'w')
    whole.run(max_steps=900)
    part = build_trainer(agent, config, ['make_tea', 'clean_stove'], seed=2,
                         out_dir=tmp_path / 'p')
    part.run(max_steps=400)
    part.save()
    resumed = build_trainer(agent, config, ['make_tea', 'clean_stove'], seed=2,
                            out_dir=tmp_path / 'p', resume=True)
    resumed.run(max_steps=900)
    buffers = (list(whole.agent.buffers().values()) if agent == 'hrl'
               else [whole.agent.buffer])
    assert buffers and all(len(b.graph) > 0 for b in buffers)
    a = checkpoint.load(whole.save(tmp_path / 'a.pt'))
    b = checkpoint.load(resumed.save(tmp_path / 'b.pt'))
    assert a['steps'] == b['steps']
    nets = (lambda c: c['subpolicies']) if agent == 'hrl' else (lambda c: [c['q']])
    for net_a, net_b in zip(nets(a), nets(b)):
        for name, tensor in net_a['online'].items():
            assert np.array_equal(tensor.numpy(), net_b['online'][name].numpy()), name


def test_a_graph_state_with_columns_of_different_lengths_is_refused():
    state = graph_of([(0, 4, -0.1, 1, False), (1, 9, 100.0, 1, True)]).state_dict()
    state['reward'] = state['reward'][:1]
    with pytest.raises(ValueError, match='different lengths'):
        TransitionGraph.from_state_dict(state)
