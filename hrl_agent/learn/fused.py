"""Several Q-learners' minibatch updates as one batched pass, bit for bit the serial updates.

A hierarchy step updates each of its K sub-policies on its own minibatch, several times
(the new task's update, then the reminds): K small networks, each update a dozen tiny
matrix products plus their Python bookkeeping. ``fused_update`` runs the updates of K
learners of one shape at once: their weights are stacked and every product of
``QLearner.update`` (the target pass of ``td_target``, ``MLPBackprop``'s forward and
backward) becomes one batched product (``baddbmm``/``bmm``) over the K slices; the TD
targets, losses and gradients of the outputs are computed on all K batches in one numpy
pass. A batched product runs the same matrix kernel on each slice as the single product
does (checked bit for bit in the tests, one torch thread), and everything else is the same
elementwise arithmetic, so the weights, optimiser states and losses are exactly those of
the serial updates. Only learners ``fusable`` covers take this path; the runner
(``UpdateRunner(fuse=True)``) runs every other job as before.
"""

import numpy as np
import torch

from hrl_agent.learn.adam import FusedAdamStep
from hrl_agent.learn.networks import CellInput, encode_cells, linear_layers, MLPBackprop


def fusable(learner) -> bool:
    """Whether ``fused_update`` computes this learner's ``update`` exactly.

    The sparse cell input, no prior, no double Q, and a target that ``td_target`` computes
    from the target network's pass (count optimism or the self-loop mask on; without them
    it is served from the target cache instead).
    """
    cfg = learner.config
    return (learner.prior is None and not cfg.double_q and cfg.known_return_share == 0
            and cfg.sparse_first_layer and cfg.input_encoding == 'one_hot_cell'
            and (cfg.count_optimism or cfg.mask_self_loops))


def fusion_key(learner, batch_size: int) -> tuple:
    """Learners with equal keys can be updated together: one config, one output width."""
    return learner.config, learner.num_actions, batch_size


class _Stack:
    """K learners' online and target parameters as slices of stacked tensors.

    Made on a fused call: each parameter (and each online ``.grad``) becomes a view of its
    slice, so the optimisers, target syncs and weight loads, which all write in place, keep
    the stack current, and a fused pass reads and writes the K networks without copies.
    ``holds`` tells whether the views still stand (a learner given a new network leaves).
    """

    def __init__(self, learners):
        self.learners = tuple(learners)
        self.nets = [(learner.online, learner.target) for learner in learners]
        self.online = _adopt([learner.online for learner in learners], grads=True)
        self.target = _adopt([learner.target for learner in learners], grads=False)
        self._params = [param for online, target in self.nets
                        for net in (online, target) for param in net.parameters()]
        self._pointers = self._views()
        for learner in learners:
            # the old MLPBackprop keeps views of the old bias tensors; the bound Adam step
            # the old gradient tensors
            learner.backprop = MLPBackprop(learner.online)
            learner.adam_step.reset()
            learner.fused_stack = self

    def _views(self) -> list:
        """Where every parameter's data (and gradient, None without one) lies now."""
        return [(param.data_ptr(), None if param.grad is None else param.grad.data_ptr())
                for param in self._params]

    def holds(self, learners) -> bool:
        """Whether this stack is these learners', in this order, all views standing.

        A gradient the stack made stays required: one dropped since (None) fails too.
        """
        return len(learners) == len(self.learners) and \
            all(a is b for a, b in zip(learners, self.learners)) and \
            all(learner.online is online and learner.target is target
                for learner, (online, target) in zip(learners, self.nets)) and \
            self._views() == self._pointers


@torch.no_grad()
def _adopt(nets, grads: bool) -> list:
    """[(weights (K, out, in), biases (K, out)[, their gradients])] per layer, input first.

    The stacks start as copies of the networks' parameters, which then become views of
    their slices (and, with ``grads``, their ``.grad`` views of the gradient stacks).
    """
    per_net = [linear_layers(net) for net in nets]
    layers = []
    for i in range(len(per_net[0])):
        weight = torch.stack([net[i].weight.detach() for net in per_net])
        bias = torch.stack([net[i].bias.detach() for net in per_net])
        stacks = (weight, bias) + ((torch.zeros_like(weight), torch.zeros_like(bias))
                                   if grads else ())
        for k, net in enumerate(per_net):
            for j, param in enumerate((net[i].weight, net[i].bias)):
                param.data = stacks[j][k]
                if grads:
                    param.grad = stacks[2 + j][k]
        layers.append(stacks)
    return layers


def stack_of(learners) -> _Stack:
    """The learners' ``_Stack``, made (their parameters moved into it) when none holds."""
    stack = getattr(learners[0], 'fused_stack', None)
    return stack if stack is not None and stack.holds(learners) else _Stack(learners)


def _cell_columns(weight: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """(K, out, B): each slice's first-layer weight columns of its batch's cells.

    ``cells`` (K, B), or (B,) for the same rows in every slice; a copy, so exact either way.
    """
    if cells.dim() == 1:
        return weight.index_select(2, cells)
    return weight.gather(2, cells.unsqueeze(1).expand(-1, weight.shape[1], -1))


def _target_pass(layers, x: CellInput, shape) -> torch.Tensor:
    """``run_network`` of each slice on its rows (batch-major, as ``first_layer`` runs).

    ``shape``: (K, rows); the rows of ``x`` are the K slices' rows one after the other, or
    (``x`` of ``rows`` rows) the same rows for every slice.
    """
    cells, rest = x.cell, x.rest
    if len(cells) == shape[1]:
        rest = rest.expand(shape[0], *rest.shape)
    else:
        cells = cells.reshape(shape)
    rest = rest.reshape(*shape, -1)
    weight, bias = layers[0][:2]
    split = weight.shape[2] - rest.shape[2]
    out = torch.baddbmm(bias.unsqueeze(1), rest, weight[:, :, split:].transpose(1, 2))
    out.add_(_cell_columns(weight, cells).transpose(1, 2))
    for weight, bias in (layer[:2] for layer in layers[1:]):
        out = torch.baddbmm(bias.unsqueeze(1), torch.relu(out), weight.transpose(1, 2))
    return out


def _online_pass(layers, x: CellInput, shape) -> list:
    """``MLPBackprop.forward`` of each slice (feature-major): every layer's output (K, out, B)."""
    cells, rest = x.cell.view(shape), x.rest.view(*shape, -1)
    weight, bias = layers[0][:2]
    split = weight.shape[2] - rest.shape[2]
    out = _cell_columns(weight, cells)
    out.baddbmm_(weight[:, :, split:], rest.transpose(1, 2))
    out.add_(bias.unsqueeze(2))
    outputs = [out]
    for weight, bias in (layer[:2] for layer in layers[1:]):
        outputs[-1].relu_()
        outputs.append(torch.baddbmm(bias.unsqueeze(2), weight, outputs[-1]))
    return outputs


def _backward(layers, outputs, x: CellInput, shape, grad_output: torch.Tensor):
    """``MLPBackprop.backward`` of each slice, into the stacked ``.grad`` tensors."""
    cells, rest = x.cell.view(shape), x.rest.view(*shape, -1)
    ones = torch.ones(shape[1])
    top = len(layers) - 1
    grad = grad_output  # batch-major (K, B, out)
    grad_t = grad_output.transpose(1, 2).contiguous()
    for i in range(top, -1, -1):
        weight, _, weight_grad, bias_grad = layers[i]
        if i == 0:
            split = weight_grad.shape[2] - rest.shape[2]
            weight_grad[:, :, :split].zero_()
            for k in range(shape[0]):
                weight_grad[k, :, :split].index_add_(1, cells[k], grad_t[k])
                torch.mm(grad_t[k], rest[k], out=weight_grad[k, :, split:])
        else:
            torch.bmm(grad_t, outputs[i - 1].transpose(1, 2), out=weight_grad)
        for k in range(shape[0]):  # the sum over rows, as mv (a batched sum rounds apart)
            torch.mv(grad_t[k], ones, out=bias_grad[k])
        if i > 0:
            below_t = torch.bmm(grad, weight).transpose(1, 2).contiguous()
            torch.ops.aten.threshold_backward.grad_input(below_t, outputs[i - 1], 0.0,
                                                         grad_input=below_t)
            if i > 1:
                grad = below_t.transpose(1, 2).contiguous()
            grad_t = below_t


@torch.no_grad()
def stacked_values(learners, x: CellInput) -> torch.Tensor:
    """(K, rows, outputs): every learner's ``run_network`` values of the same rows."""
    return _target_pass(stack_of(learners).online, x, (len(learners), len(x.cell)))


def _next_values(learners, batches, values: np.ndarray) -> np.ndarray:
    """``td_target``'s max over the next observation's values, per row, for all K batches."""
    cfg = learners[0].config
    next_obs = np.concatenate([batch.next_obs for batch in batches])
    shared = all(learner.counts is learners[0].counts for learner in learners)
    if shared:
        rows = learners[0].counts.row_indices(next_obs)
    values = values.reshape(len(next_obs), -1)
    choice = values
    if cfg.count_optimism:
        untried = ~learners[0].counts.tried[rows] if shared else np.concatenate(
            [learner.untried(batch.next_obs) for learner, batch in zip(learners, batches)])
        values = np.where(untried, np.float32(cfg.untried_value), values)
        choice = values
    if cfg.mask_self_loops:
        loops = learners[0].counts.no_ops(next_obs, rows) if shared else np.concatenate(
            [learner.loops(batch.next_obs) for learner, batch in zip(learners, batches)])
        loops &= ~loops.all(axis=1, keepdims=True)
        choice = np.where(loops, -np.inf, choice)
    return values[np.arange(len(values)), choice.argmax(axis=1)]


@torch.no_grad()
def fused_update(learners, batches) -> list:
    """``[learner.update(batch) for ...]`` in one batched pass: the TD losses, in order.

    Every learner ``fusable``, all with one ``fusion_key``, none twice.
    """
    cfg = learners[0].config
    shape = (len(learners), len(batches[0].obs))
    rows = np.arange(shape[1])
    stack = stack_of(learners)
    next_inputs = encode_cells(np.concatenate([b.next_obs for b in batches]).astype(np.float32))
    next_values = _target_pass(stack.target, next_inputs, shape).numpy()
    next_q = _next_values(learners, batches, next_values).reshape(shape)
    reward = np.stack([batch.reward for batch in batches])
    terminated = np.stack([batch.terminated for batch in batches])
    target = reward + np.float32(cfg.gamma) * ~terminated * next_q
    if cfg.return_bound and all(batch.bound is not None for batch in batches):
        target = np.maximum(target, np.stack([batch.bound for batch in batches]))
    elif cfg.return_bound:  # some batches without bounds: as td_target, batch by batch
        target = np.stack([np.maximum(t, b.bound) if b.bound is not None else t
                           for t, b in zip(target, batches)])
    target = target.astype(np.float32)
    layers = stack.online
    inputs = encode_cells(np.concatenate([batch.obs for batch in batches]))
    outputs = _online_pass(layers, inputs, shape)
    q_all = outputs[-1].transpose(1, 2).numpy()
    actions = np.stack([batch.action for batch in batches]).astype(np.int64)
    q = np.take_along_axis(q_all, actions[:, :, None], axis=2)[:, :, 0]
    diff = q - target
    if cfg.loss == 'mse':
        losses = [float(np.dot(row, row)) / len(row) for row in diff]
        grad_q = diff * np.float32(2.0 / shape[1])
    else:
        size = np.abs(diff)
        huber = np.where(size < 1.0, 0.5 * diff * diff, size - 0.5)
        losses = [float(row.mean()) for row in huber]
        grad_q = np.clip(diff, -1.0, 1.0) * np.float32(1.0 / shape[1])
    grad_out = np.zeros(q_all.shape, np.float32)
    for k in range(shape[0]):
        grad_out[k, rows, actions[k]] = grad_q[k]
    _backward(layers, outputs, inputs, shape, torch.from_numpy(grad_out))
    FusedAdamStep.step_all([(learner.adam_step, learner.optimizer) for learner in learners])
    for learner in learners:
        learner.count_update()
    return losses
