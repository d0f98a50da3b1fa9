"""Q-networks: shapes, seeded initialisation, output growth, numpy forward pass."""

import torch

from hrl_agent.learn.networks import grow_output, init_network, NumpyQNetwork, q_network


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
