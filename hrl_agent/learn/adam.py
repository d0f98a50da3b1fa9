"""A fused CPU Adam step without ``torch.optim.Adam.step``'s Python bookkeeping."""

import torch


class FusedAdamStep:
    """``step()`` of a fused ``torch.optim.Adam``, calling its kernel on its own state.

    ``Adam.step`` spends a quarter to a third of its time on these MLPs in Python bookkeeping
    around what a fused CPU Adam computes: the step counts' increment, then one
    ``torch._fused_adam_`` kernel. This makes the same two calls on the optimiser's own tensors and
    hyperparameters, so arithmetic and state are the optimiser's (tested bit for bit). The
    first step, and every step after the optimiser, its state or a gradient tensor changed,
    goes through ``optimizer.step()`` (which creates the state); so does every step of an
    optimiser with settings this does not handle (amsgrad, weight decay, several groups).
    """

    def __init__(self):
        self._bound = None

    def reset(self):
        """Forget the optimiser's tensors (its state was loaded or replaced)."""
        self._bound = None

    def step(self, optimizer: torch.optim.Adam):
        """One Adam step on the parameters' current ``.grad``."""
        bound = self._bound
        if bound is None or bound[0] is not optimizer or not self._current(bound):
            optimizer.step()
            self._bound = self._bind(optimizer)
            return
        _, group, tensors = bound
        _kernel(tensors, group['lr'], group['betas'], group['eps'])

    @staticmethod
    def step_all(pairs):
        """``step`` of every (``FusedAdamStep``, optimiser) pair, the bound ones in one call.

        The CPU kernel steps each tensor on its own, so one call over several optimisers'
        tensors (with equal hyperparameters) computes what a call per optimiser does.
        """
        calls = {}  # (lr, betas, eps) -> the six tensor lists of the optimisers stepped
        for adam_step, optimizer in pairs:
            bound = adam_step._bound
            if bound is None or bound[0] is not optimizer or not adam_step._current(bound):
                adam_step.step(optimizer)
                continue
            _, group, tensors = bound
            lists = calls.setdefault((group['lr'], tuple(group['betas']), group['eps']),
                                     tuple([] for _ in tensors))
            for into, part in zip(lists, tensors):
                into.extend(part)
        for (lr, betas, eps), tensors in calls.items():
            _kernel(tensors, lr, betas, eps)

    @staticmethod
    def _current(bound) -> bool:
        _, group, (params, grads, exp_avgs, _, _, _) = bound
        return all(p.grad is g for p, g in zip(params, grads)) and \
            group['params'][0] is params[0] and len(group['params']) == len(params) and \
            bound[0].state[params[0]].get('exp_avg') is exp_avgs[0]

    @staticmethod
    def _bind(optimizer):
        if len(optimizer.param_groups) != 1:
            return None
        group = optimizer.param_groups[0]
        plain = group.get('fused') and not group.get('amsgrad') and not group.get('maximize') \
            and group.get('weight_decay') == 0 and not group.get('differentiable') \
            and not group.get('capturable') and not group.get('decoupled_weight_decay') \
            and not isinstance(group['lr'], torch.Tensor)
        params = list(group['params'])
        states = [optimizer.state.get(p, {}) for p in params]
        if not plain or any(p.grad is None or 'exp_avg' not in st for p, st in
                            zip(params, states)) or any(p.dtype != torch.float32 or
                                                        p.device.type != 'cpu' for p in params):
            return None
        return (optimizer, group, (params, [p.grad for p in params],
                                   [st['exp_avg'] for st in states],
                                   [st['exp_avg_sq'] for st in states], [],
                                   [st['step'] for st in states]))


def _kernel(tensors, lr: float, betas, eps: float):
    """The step counts' increment, then the fused kernel: what the optimiser's step calls."""
    beta1, beta2 = betas
    torch._foreach_add_(tensors[5], 1)
    torch._fused_adam_(*tensors, amsgrad=False, lr=lr, beta1=beta1, beta2=beta2,
                       weight_decay=0.0, eps=eps, maximize=False, grad_scale=None,
                       found_inf=None)
