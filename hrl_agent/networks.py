"""Q-networks: plain ReLU MLPs, seeded initialisation, output growth, a numpy forward pass."""

import math

import numpy as np
import torch
from torch import nn


def q_network(in_size: int, hidden_sizes, out_size: int) -> nn.Sequential:
    """An MLP ``in -> hidden... -> out`` with ReLU between layers and a linear output."""
    layers = []
    width = in_size
    for hidden in hidden_sizes:
        layers += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    layers.append(nn.Linear(width, out_size))
    return nn.Sequential(*layers)


def linear_layers(net: nn.Module) -> list:
    """The ``nn.Linear`` layers of a network, input first."""
    return [m for m in net.modules() if isinstance(m, nn.Linear)]


@torch.no_grad()
def init_network(net: nn.Module, generator: torch.Generator):
    """Re-initialise every linear layer from ``generator`` (torch's default ranges).

    Weights and biases are drawn from U(-1/sqrt(fan_in), 1/sqrt(fan_in)), the distribution of
    ``nn.Linear.reset_parameters``, but from a private generator so that a seed alone fixes
    the weights and the global torch RNG is never touched.
    """
    for layer in linear_layers(net):
        bound = 1.0 / math.sqrt(layer.in_features)
        layer.weight.uniform_(-bound, bound, generator=generator)
        layer.bias.uniform_(-bound, bound, generator=generator)


@torch.no_grad()
def grow_output(net: nn.Sequential, extra: int, generator: torch.Generator) -> nn.Sequential:
    """A copy of ``net`` whose output layer has ``extra`` more units.

    The existing rows are copied unchanged, so the existing outputs are exactly what they
    were; the new rows are drawn like a fresh layer (``init_network``'s range).
    """
    layers = list(net)
    old = layers[-1]
    new = nn.Linear(old.in_features, old.out_features + extra)
    bound = 1.0 / math.sqrt(old.in_features)
    new.weight.uniform_(-bound, bound, generator=generator)
    new.bias.uniform_(-bound, bound, generator=generator)
    new.weight[:old.out_features] = old.weight
    new.bias[:old.out_features] = old.bias
    return nn.Sequential(*layers[:-1], new)


class NumpyQNetwork:
    """A numpy copy of a ReLU MLP for single-observation inference (no autograd, no torch)."""

    def __init__(self, state_dict: dict):
        weights = [k for k in state_dict if k.endswith('.weight')]
        weights.sort(key=lambda k: int(k.split('.')[0]))
        self.layers = []
        for key in weights:
            bias = key[:-len('weight')] + 'bias'
            self.layers.append((
                np.ascontiguousarray(state_dict[key].detach().cpu().numpy().T, np.float32),
                state_dict[bias].detach().cpu().numpy().astype(np.float32)))
        if not self.layers:
            raise ValueError('state dict holds no linear layers')

    @property
    def in_size(self) -> int:
        """Observation size."""
        return self.layers[0][0].shape[0]

    @property
    def out_size(self) -> int:
        """Number of outputs."""
        return self.layers[-1][0].shape[1]

    def __call__(self, obs) -> np.ndarray:
        """Q-values of one observation (1-D) or a batch (2-D).

        ``einsum`` rather than ``@``: it runs in numpy's own loops, while ``@`` goes to
        OpenBLAS, whose worker threads made a single forward pass many times
        slower on a busy 2-core machine.
        """
        x = np.asarray(obs, dtype=np.float32)
        last = len(self.layers) - 1
        for i, (weight, bias) in enumerate(self.layers):
            x = np.einsum('...i,ij->...j', x, weight) + bias
            if i < last:
                np.maximum(x, 0.0, out=x)
        return x
