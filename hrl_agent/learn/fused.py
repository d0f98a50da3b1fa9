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

from hrl_agent.learn.networks import CellInput, encode_cells, linear_layers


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


@torch.no_grad()
def _stacked(nets) -> list:
    """[(weights (K, out, in), biases (K, out))] per layer, input first: copies."""
    per_net = [linear_layers(net) for net in nets]
    return [(torch.stack([layers[i].weight for layers in per_net]),
             torch.stack([layers[i].bias for layers in per_net]))
            for i in range(len(per_net[0]))]


def _cell_columns(weight: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """(K, out, B): each slice's first-layer weight columns of its batch's cells."""
    return torch.stack([weight[k].index_select(1, cells[k]) for k in range(len(cells))])


def _target_pass(layers, x: CellInput, shape) -> torch.Tensor:
    """``run_network`` of each slice on its rows (batch-major, as ``first_layer`` runs)."""
    cells, rest = x.cell.view(shape), x.rest.view(*shape, -1)
    weight, bias = layers[0]
    split = weight.shape[2] - rest.shape[2]
    out = torch.baddbmm(bias.unsqueeze(1), rest, weight[:, :, split:].transpose(1, 2))
    out.add_(_cell_columns(weight, cells).transpose(1, 2))
    for weight, bias in layers[1:]:
        out = torch.baddbmm(bias.unsqueeze(1), torch.relu(out), weight.transpose(1, 2))
    return out


def _online_pass(layers, x: CellInput, shape) -> list:
    """``MLPBackprop.forward`` of each slice (feature-major): every layer's output (K, out, B)."""
    cells, rest = x.cell.view(shape), x.rest.view(*shape, -1)
    weight, bias = layers[0]
    split = weight.shape[2] - rest.shape[2]
    out = _cell_columns(weight, cells)
    out.baddbmm_(weight[:, :, split:], rest.transpose(1, 2))
    out.add_(bias.unsqueeze(2))
    outputs = [out]
    for weight, bias in layers[1:]:
        outputs[-1].relu_()
        outputs.append(torch.baddbmm(bias.unsqueeze(2), weight, outputs[-1]))
    return outputs


def _backward(learners, layers, outputs, x: CellInput, shape, grad_output: torch.Tensor):
    """``MLPBackprop.backward`` of each slice, into each learner's ``.grad`` tensors."""
    cells, rest = x.cell.view(shape), x.rest.view(*shape, -1)
    own = [linear_layers(learner.online) for learner in learners]
    ones = torch.ones(shape[1])
    top = len(layers) - 1
    grad = grad_output  # batch-major (K, B, out)
    grad_t = grad_output.transpose(1, 2).contiguous()
    for i in range(top, -1, -1):
        if i == 0:
            for k, per_learner in enumerate(own):
                weight_grad = per_learner[0].weight.grad
                split = weight_grad.shape[1] - rest.shape[2]
                weight_grad[:, :split].zero_()
                weight_grad[:, :split].index_add_(1, cells[k], grad_t[k])
                torch.mm(grad_t[k], rest[k], out=weight_grad[:, split:])
        else:
            weight_grads = torch.bmm(grad_t, outputs[i - 1].transpose(1, 2))
            for k, per_learner in enumerate(own):
                per_learner[i].weight.grad.copy_(weight_grads[k])
        for k, per_learner in enumerate(own):
            torch.mv(grad_t[k], ones, out=per_learner[i].bias.grad)
        if i > 0:
            below_t = torch.bmm(grad, layers[i][0]).transpose(1, 2).contiguous()
            torch.ops.aten.threshold_backward.grad_input(below_t, outputs[i - 1], 0.0,
                                                         grad_input=below_t)
            if i > 1:
                grad = below_t.transpose(1, 2).contiguous()
            grad_t = below_t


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
        loops = learners[0].counts.loops[rows] if shared else np.concatenate(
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
    next_inputs = encode_cells(np.concatenate([b.next_obs for b in batches]).astype(np.float32))
    next_values = _target_pass(_stacked([learner.target for learner in learners]),
                               next_inputs, shape).numpy()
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
    layers = _stacked([learner.online for learner in learners])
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
    _backward(learners, layers, outputs, inputs, shape, torch.from_numpy(grad_out))
    for learner in learners:
        learner.adam_step.step(learner.optimizer)
        learner.count_update()
    return losses
