"""Q-networks: ReLU MLPs, seeded init, output growth, written-out backprop, numpy forward."""

import copy
import math
import typing

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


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


GRID_SIZE = 20  # x and y are 0..19 (shared/design/kitchen.md)


def encoded_size(encoding: str, obs_size: int) -> int:
    """Width of the network input that ``encode`` makes of an ``obs_size`` observation."""
    if encoding == 'one_hot_xy':
        return obs_size - 2 + 2 * GRID_SIZE
    if encoding == 'one_hot_cell':
        return obs_size - 2 + GRID_SIZE * GRID_SIZE
    return obs_size


def encode(obs, encoding: str) -> torch.Tensor:
    """The network input of a batch of observations (rows, obs_size), float32.

    'raw' is the observation as numbers; 'one_hot_xy' replaces x and y (indices 0 and 1)
    by a one-hot of each (20 + 20 inputs); 'one_hot_cell' by one one-hot of the cell
    (400 inputs). The flags and task bits follow as they are. A one-hot position lets the
    first layer give every column, row or cell its own weights, as a table does.
    """
    if encoding == 'raw':
        return obs if isinstance(obs, torch.Tensor) else torch.from_numpy(np.asarray(obs))
    rows = np.asarray(obs.numpy() if isinstance(obs, torch.Tensor) else obs)
    rows = rows.reshape(-1, rows.shape[-1])
    x = rows[:, 0].astype(np.int64)
    y = rows[:, 1].astype(np.int64)
    if encoding == 'one_hot_xy':
        position = np.zeros((len(rows), 2 * GRID_SIZE), np.float32)
        position[np.arange(len(rows)), x] = 1.0
        position[np.arange(len(rows)), GRID_SIZE + y] = 1.0
    else:
        position = np.zeros((len(rows), GRID_SIZE * GRID_SIZE), np.float32)
        position[np.arange(len(rows)), y * GRID_SIZE + x] = 1.0
    return torch.from_numpy(np.concatenate([position, rows[:, 2:].astype(np.float32)], 1))


class CellInput(typing.NamedTuple):
    """A batch of 'one_hot_cell' inputs without the one-hot: the hot column and the rest.

    The first layer's product with the one-hot input is the weight column of the cell plus
    the product over the other inputs; ``first_layer`` and ``MLPBackprop`` compute it so.
    """

    cell: torch.Tensor
    """int64 (rows,): the cell ``y * 20 + x``, the row's hot input."""
    rest: torch.Tensor
    """float32 (rows, obs_size - 2): the flags and task bits, the inputs after the one-hot."""


def encode_cells(obs) -> CellInput:
    """The 'one_hot_cell' input of a batch of observations (rows, obs_size), kept sparse."""
    rows = np.asarray(obs.numpy() if isinstance(obs, torch.Tensor) else obs)
    rows = rows.reshape(-1, rows.shape[-1])
    cell = rows[:, 1].astype(np.int64) * GRID_SIZE + rows[:, 0].astype(np.int64)
    return CellInput(torch.from_numpy(cell), torch.from_numpy(rows[:, 2:].astype(np.float32)))


def first_layer(layer: nn.Linear, x: CellInput) -> torch.Tensor:
    """The output (rows, out) of ``layer`` on the one-hot input that ``x`` stands for."""
    weight = layer.weight
    out = torch.addmm(layer.bias, x.rest, weight[:, layer.in_features - x.rest.shape[1]:].t())
    return out.add_(weight.index_select(1, x.cell).t())


def run_network(net: nn.Module, x) -> torch.Tensor:
    """``net(x)``, where ``x`` may be a ``CellInput`` (its first layer then runs sparse).

    The layers' own functions are called directly (the kernels ``nn.Linear`` and ``nn.ReLU``
    call): on these small products the modules' call machinery is a sizeable share of the
    time.
    """
    modules = list(net) if isinstance(net, nn.Sequential) else [net]
    if isinstance(x, CellInput):
        out, modules = first_layer(modules[0], x), modules[1:]
    else:
        out = x
    for module in modules:
        if type(module) is nn.Linear:
            out = F.linear(out, module.weight, module.bias)
        elif type(module) is nn.ReLU:
            out = torch.relu(out)
        else:
            out = module(out)
    return out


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


class MLPBackprop:
    """Forward and backward passes of a ``q_network`` MLP without autograd.

    The passes compute what autograd computes for ``nn.Linear`` and ``nn.ReLU`` (equal up to
    float rounding), into buffers kept from one call to the next: the activations of the last
    forward pass and every parameter's ``.grad``, which ``backward`` overwrites, so that a
    ``torch.optim`` optimiser steps on them as after ``loss.backward()``. Buffers are made for
    the batch size of the last call and remade when it changes.

    Activations are kept feature-major, ``(features, batch)``, so that every large product
    has the weight matrix as its left operand (``W @ H``): MKL splits that form over two
    threads, not autograd's ``H @ W.t()`` (32 x 1000 x 500, measured: 0.22 ms against 0.88
    on two threads, 0.51 against 0.67 on one). The input gradient of a layer is computed
    batch-major (``G @ W``, the fast form of that product) and transposed once.

    A ``CellInput`` batch skips the one-hot: the first layer gathers the cells' weight
    columns and multiplies only the other inputs, and its weight gradient is the product on
    those inputs' columns plus the batch's gradient columns added into the cells' columns
    (every other cell column 0), a dense ``.grad`` as for a dense input.
    """

    def __init__(self, net: nn.Module):
        self.net = net
        self.layers = linear_layers(net)
        self._batch = None
        with torch.no_grad():
            for layer in self.layers:
                for param in (layer.weight, layer.bias):
                    if param.grad is None or param.grad.shape != param.shape:
                        param.grad = torch.zeros_like(param)
        # column views of the biases (optimisers and load_state_dict write them in place)
        self._bias_columns = [layer.bias.detach().unsqueeze(1) for layer in self.layers]
        self._cells = None  # the last forward's CellInput, None after a dense input

    def __deepcopy__(self, memo):
        """A backprop made afresh on the copied network.

        A plain copy would turn the bias column views into tensors of their own, which the
        copy's optimiser never writes. Scratch buffers and the last forward's input are not
        carried over.
        """
        return MLPBackprop(copy.deepcopy(self.net, memo))

    def _buffers(self, batch: int):
        if batch != self._batch:
            self._batch = batch
            self._ones = torch.ones(batch)
            self._input_t = torch.empty(self.layers[0].in_features, batch)
            self._outputs_t = [torch.empty(layer.out_features, batch) for layer in self.layers]
            # d loss / d output: batch-major for the hidden layers, feature-major for all
            self._grads = [torch.empty(batch, layer.out_features) for layer in self.layers[:-1]]
            self._grads_t = [torch.empty(layer.out_features, batch) for layer in self.layers]

    @torch.no_grad()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Outputs (batch, out) of a batch ``x`` (batch, in), a view of a buffer.

        ``x`` may be of any real dtype (a uint8 batch of observations is converted as it is
        copied in), or a ``CellInput``.
        """
        cells = x if isinstance(x, CellInput) else None
        self._cells = cells
        self._buffers(len(x.cell) if cells is not None else x.shape[0])
        x_t = self._input_t
        if cells is None:
            x_t.copy_(x.t())
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            out_t = self._outputs_t[i]
            if i == 0 and cells is not None:
                torch.index_select(layer.weight, 1, cells.cell, out=out_t)
                out_t.addmm_(self._rest_columns(cells), cells.rest.t())
                out_t.add_(self._bias_columns[0])
            else:
                torch.addmm(self._bias_columns[i], layer.weight, x_t, out=out_t)
            if i < last:
                out_t.relu_()
            x_t = out_t
        return x_t.t()

    @torch.no_grad()
    def forward_one(self, x: torch.Tensor) -> torch.Tensor:
        """Outputs (1-D) of one float observation of shape (in,) or (1, in), or a ``CellInput``.

        Matrix-vector products (``addmv``): about a fifth faster than the batch path for one
        row. No buffers, so any thread may call it.
        """
        last = len(self.layers) - 1
        cells = x if isinstance(x, CellInput) else None
        x = x.rest.reshape(-1) if cells is not None else x.reshape(-1)
        for i, layer in enumerate(self.layers):
            if i == 0 and cells is not None:
                x = torch.addmv(layer.bias, self._rest_columns(cells), x)
                x.add_(layer.weight[:, int(cells.cell[0])])
            else:
                x = torch.addmv(layer.bias, layer.weight, x)
            if i < last:
                x.relu_()
        return x

    @torch.no_grad()
    def backward(self, grad_output: torch.Tensor):
        """Write d loss / d parameter into every ``.grad``, given d loss / d output.

        ``grad_output`` (batch, out) belongs to the inputs of the last ``forward`` call.
        """
        top = len(self.layers) - 1
        grad = grad_output  # only read
        grad_t = self._grads_t[top]
        grad_t.copy_(grad_output.t())
        for i in range(top, -1, -1):
            layer = self.layers[i]
            inputs_t = self._outputs_t[i - 1] if i > 0 else self._input_t
            if i == 0 and self._cells is not None:
                self._cell_gradient(grad_t)
            else:
                torch.mm(grad_t, inputs_t.t(), out=layer.weight.grad)
            torch.mv(grad_t, self._ones, out=layer.bias.grad)  # the sum over the batch
            if i > 0:
                below, below_t = self._grads[i - 1], self._grads_t[i - 1]
                torch.mm(grad, layer.weight, out=below)
                below_t.copy_(below.t())
                # ReLU's backward: zero where the ReLU output is 0
                torch.ops.aten.threshold_backward.grad_input(below_t, inputs_t, 0.0,
                                                             grad_input=below_t)
                if i > 1:  # the batch-major copy feeds the next layer's input gradient
                    below.copy_(below_t.t())
                grad, grad_t = below, below_t

    def _rest_columns(self, cells: CellInput) -> torch.Tensor:
        """The first layer's weight columns of the inputs after the one-hot (a view)."""
        weight = self.layers[0].weight
        return weight[:, weight.shape[1] - cells.rest.shape[1]:]

    def _cell_gradient(self, grad_t: torch.Tensor):
        """The first layer's weight gradient of the last forward's ``CellInput``."""
        cells = self._cells
        grad = self.layers[0].weight.grad
        split = grad.shape[1] - cells.rest.shape[1]
        one_hot = grad[:, :split]
        one_hot.zero_()
        one_hot.index_add_(1, cells.cell, grad_t)
        torch.mm(grad_t, cells.rest, out=grad[:, split:])
