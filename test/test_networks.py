"""Q-networks: shapes, seeded initialisation, output growth, numpy forward, sparse input."""

import numpy as np
import pytest
import torch

from hrl_agent.learn.networks import encode, encode_cells, grow_output, init_network, \
    MLPBackprop, NumpyQNetwork, q_network, run_network


def test_shape_and_layers():
    net = q_network(29, (1000, 500), 29)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(29, 1000), (1000, 500),
                                                                  (500, 29)]
    assert net(torch.zeros(4, 29)).shape == (4, 29)


def test_seeded_init_is_reproducible_and_private():
    a, b = q_network(29, (8,), 3), q_network(29, (8,), 3)
    before = torch.get_rng_state()
    init_network(a, torch.Generator().manual_seed(5))
    init_network(b, torch.Generator().manual_seed(5))
    assert torch.equal(torch.get_rng_state(), before)
    for p, q in zip(a.parameters(), b.parameters()):
        assert torch.equal(p, q)
    init_network(b, torch.Generator().manual_seed(6))
    assert not torch.equal(a[0].weight, b[0].weight)


def test_grow_output_keeps_old_outputs():
    net = q_network(29, (8,), 3)
    init_network(net, torch.Generator().manual_seed(1))
    grown = grow_output(net, 1, torch.Generator().manual_seed(2))
    x = torch.rand(5, 29)
    with torch.no_grad():
        old, new = net(x), grown(x)
    assert new.shape == (5, 4)
    assert torch.allclose(new[:, :3], old)


def test_numpy_forward_matches_torch():
    net = q_network(29, (32, 16), 7)
    init_network(net, torch.Generator().manual_seed(3))
    x = torch.rand(6, 29)
    numpy_net = NumpyQNetwork(net.state_dict())
    assert (numpy_net.in_size, numpy_net.out_size) == (29, 7)
    with torch.no_grad():
        expected = net(x).numpy()
    assert abs(numpy_net(x.numpy()) - expected).max() < 1e-5
    assert abs(numpy_net(x[0].numpy()) - expected[0]).max() < 1e-5


def cell_observations(rows, seed, cells=None):
    """Observations of the kitchen's layout (x, y, 27 bits); ``cells`` limits the cells."""
    rng = np.random.default_rng(seed)
    flat = rng.choice(cells if cells is not None else 400, rows)
    obs = rng.integers(0, 2, (rows, 29)).astype(np.uint8)
    obs[:, 0], obs[:, 1] = flat % 20, flat // 20
    return obs


def test_cell_input_stands_for_the_one_hot():
    obs = cell_observations(16, 0)
    dense = encode(obs, 'one_hot_cell')
    cells = encode_cells(obs)
    assert cells.cell.dtype == torch.int64 and cells.rest.dtype == torch.float32
    assert torch.equal(dense[torch.arange(16), cells.cell], torch.ones(16))
    assert dense[:, :400].sum() == 16
    assert torch.equal(dense[:, 400:], cells.rest)


@pytest.mark.parametrize('seed', [0, 1])
def test_sparse_first_layer_computes_the_dense_passes(seed):
    net = q_network(427, (64, 32), 7)
    init_network(net, torch.Generator().manual_seed(seed))
    # 40 rows over 12 cells: cells repeat within the batch, and 388 cells have no row
    used = np.random.default_rng(seed).choice(400, 12, replace=False)
    obs = cell_observations(40, seed, used)
    dense, sparse = encode(obs, 'one_hot_cell'), encode_cells(obs)
    grad_out = torch.randn(40, 7, generator=torch.Generator().manual_seed(seed))
    backprop = MLPBackprop(net)
    want = backprop.forward(dense).clone()
    backprop.backward(grad_out)
    want_grads = [p.grad.clone() for p in net.parameters()]
    for _ in range(2):  # the second pass reuses the buffers and overwrites the gradients
        got = backprop.forward(sparse)
        assert torch.allclose(got, want, atol=1e-5)
        backprop.backward(grad_out)
        for param, expected in zip(net.parameters(), want_grads):
            assert param.grad.shape == param.shape
            assert torch.allclose(param.grad, expected, atol=1e-5)
    untouched = np.setdiff1d(np.arange(400), used)
    assert torch.count_nonzero(net[0].weight.grad[:, untouched]) == 0
    assert torch.count_nonzero(net[0].weight.grad[:, used]) > 0
    with torch.no_grad():
        assert torch.allclose(run_network(net, sparse), net(dense), atol=1e-5)
        assert torch.equal(run_network(net, dense), net(dense))
    one = backprop.forward_one(encode_cells(obs[:1]))
    assert one.shape == (7,) and torch.allclose(one, want[0], atol=1e-5)


def test_a_dense_pass_after_a_sparse_one_is_the_dense_pass():
    net = q_network(427, (16,), 3)
    init_network(net, torch.Generator().manual_seed(4))
    obs = cell_observations(8, 2)
    dense = encode(obs, 'one_hot_cell')
    backprop = MLPBackprop(net)
    want = backprop.forward(dense).clone()
    backprop.backward(torch.ones(8, 3))
    want_grads = [p.grad.clone() for p in net.parameters()]
    backprop.forward(encode_cells(cell_observations(8, 3)))
    backprop.backward(torch.ones(8, 3))
    assert torch.equal(backprop.forward(dense), want)
    backprop.backward(torch.ones(8, 3))
    for param, expected in zip(net.parameters(), want_grads):
        assert torch.equal(param.grad, expected)
