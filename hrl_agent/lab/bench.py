"""Training throughput of the DQN and HRL agents, beside the thesis and Stable-Baselines3.

``hrl_bench`` measures, with the thesis hyperparameter sets unchanged (1000/500 MLPs, batch
32), environment steps per second and network updates per second during training, over a
fixed window after warm-up: the DQN for ``--dqn-window`` steps once its replay buffer can fill
a batch, the HRL for ``--hrl-cycles`` whole cycles after its first. In the same run it
measures Stable-Baselines3's DQN on the same environment with the same hyperparameters (when
``stable-baselines3`` is installed; see ``requirements-bench.txt``) and breaks one Q-network
update into its pieces (sampling, target computation, forward, backward, optimizer step, and
the action selection of one environment step): the DQN agent's own update, on its buffer at
the end of its window, and a plain autograd update of the same MLP with each Adam
implementation for reference. Beside wall-clock rates it reports the share of the window the
process was on a CPU (below 1 when other processes share the core) and the target cache's hit
rate. ``--quick`` runs everything smoke-sized.
"""

import argparse
import contextlib
import dataclasses
import json
import os
import platform
import sys
import time

import numpy as np
import torch

from kitchen_sim.vocabulary import NUM_ACTIONS, OBS_SIZE

# Table 4.1 (make_pancakes, one task): steps to threshold and wall time on a V100.
THESIS_RUNS = {
    'dqn': {'steps': 4.98e5, 'seconds': 34 * 60},
    'hrl': {'steps': 4.88e6, 'seconds': 3 * 3600 + 32 * 60},
}
TARGET_FACTORS = {'dqn': 2.0, 'hrl': 3.0}
TARGET_VS_SB3 = 2.0
BENCH_TASK = 'make_pancakes'


def thesis_steps_per_second(agent: str) -> float:
    """Environment steps per second implied by the thesis's table 4.1."""
    run = THESIS_RUNS[agent]
    return run['steps'] / run['seconds']


# --- per-update breakdown ---------------------------------------------------------------
def _mlp(hidden):
    layers, width = [], OBS_SIZE
    for size in hidden:
        layers += [torch.nn.Linear(width, size), torch.nn.ReLU()]
        width = size
    layers.append(torch.nn.Linear(width, NUM_ACTIONS))
    return torch.nn.Sequential(*layers)


def update_breakdown(hidden=(1000, 500), batch_size=32, capacity=1_000_000, gamma=0.85,
                     lr=2.5e-4, repeats=300, optimizer='foreach', seed=0) -> dict:
    """Time each piece of one DQN update of a ``hidden`` MLP, in milliseconds (mean).

    The pieces are the ones every update of both agents runs: ``sample`` (a uniform batch
    from a preallocated ring buffer, to tensors), ``target`` (the target network's max over
    the next observations and the TD target), ``forward`` (Q of the taken actions and the
    squared TD error), ``backward`` (zero_grad and backprop), ``optimizer`` (one Adam step), and
    ``act`` (one greedy action for one observation, the per-step network cost).

    :param optimizer: Adam implementation: ``foreach``, ``fused`` or ``single`` (for-loop).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    online, target = _mlp(hidden), _mlp(hidden)
    target.load_state_dict(online.state_dict())
    flags = {'foreach': {'foreach': True}, 'fused': {'fused': True},
             'single': {'foreach': False}}
    if optimizer not in flags:
        raise ValueError(f'optimizer {optimizer!r} not in {sorted(flags)}')
    adam = torch.optim.Adam(online.parameters(), lr=lr, **flags[optimizer])
    # like the agents' replay buffers: uint8 observations, converted per batch
    observations = rng.integers(2, size=(capacity, OBS_SIZE), dtype=np.uint8)
    next_observations = rng.integers(2, size=(capacity, OBS_SIZE), dtype=np.uint8)
    actions = rng.integers(NUM_ACTIONS, size=capacity).astype(np.int64)
    rewards = rng.random(capacity, dtype=np.float32)
    dones = (rng.random(capacity) < 0.01).astype(np.float32)
    one_obs = torch.from_numpy(observations[:1]).float()
    pieces = ('act', 'sample', 'target', 'forward', 'backward', 'optimizer')
    totals = dict.fromkeys(pieces, 0.0)
    clock = time.perf_counter
    for rep in range(repeats + 20):
        marks = [clock()]
        with torch.inference_mode():
            int(online(one_obs).argmax())
        marks.append(clock())
        idx = rng.integers(capacity, size=batch_size)
        obs = torch.from_numpy(observations[idx]).float()
        nxt = torch.from_numpy(next_observations[idx]).float()
        act = torch.from_numpy(actions[idx])
        rew = torch.from_numpy(rewards[idx])
        done = torch.from_numpy(dones[idx])
        marks.append(clock())
        with torch.no_grad():
            td_target = rew + gamma * (1.0 - done) * target(nxt).max(dim=1).values
        marks.append(clock())
        q_taken = online(obs).gather(1, act.unsqueeze(1)).squeeze(1)
        loss = torch.nn.functional.mse_loss(q_taken, td_target)
        marks.append(clock())
        adam.zero_grad(set_to_none=True)
        loss.backward()
        marks.append(clock())
        adam.step()
        marks.append(clock())
        if rep >= 20:
            for name, start, end in zip(pieces, marks, marks[1:]):
                totals[name] += end - start
    result = {name: 1e3 * total / repeats for name, total in totals.items()}
    result['update'] = sum(result[name] for name in pieces if name != 'act')
    params = sum(p.numel() for p in online.parameters())
    result['parameters'] = params
    # Adam reads param, grad, both moments and writes param and both moments: 7 float32 each.
    result['optimizer_gb_per_s'] = 7 * 4 * params / (result['optimizer'] * 1e-3) / 1e9
    # forward + backward of a batch: about 3 x 2 x batch x params multiply-adds.
    flops = 6 * batch_size * params
    result['forward_backward_gflop_per_s'] = flops / (
        (result['forward'] + result['backward']) * 1e-3) / 1e9
    return result


def learner_breakdown(learner, buffer, batch_size: int, repeats: int = 300,
                      seed: int = 0) -> dict:
    """Time each piece of ``learner``'s own update on ``buffer``, in milliseconds (mean).

    The pieces of ``QLearner.update``: ``sample`` (a batch of ``buffer``), ``target`` (the TD
    target, through the target cache), ``forward`` (Q of the taken actions and the loss),
    ``backward`` (the gradients), ``optimizer`` (the Adam step); and ``act``, one greedy
    action. The updates are real: they go on training ``learner``. ``hit_rate`` is the share
    of next observations the cache served over these updates.
    """
    rng = np.random.default_rng(seed)
    pieces = ('act', 'sample', 'target', 'forward', 'backward', 'optimizer')
    totals = dict.fromkeys(pieces, 0.0)
    cache = learner.target_cache
    one_obs = torch.from_numpy(buffer.obs[:1]).float()
    clock = time.perf_counter
    warm = 20
    for rep in range(repeats + warm):
        if rep == warm:
            lookups, computed = cache.lookups, cache.computed
        marks = [clock()]
        learner.greedy(one_obs)
        marks.append(clock())
        batch = buffer.sample(batch_size, rng)
        marks.append(clock())
        target = learner.td_target(batch)
        marks.append(clock())
        q, actions, loss = learner.forward(batch, target)
        marks.append(clock())
        learner.backward(q, actions, target)
        marks.append(clock())
        learner.adam_step.step(learner.optimizer)
        learner.count_update()
        marks.append(clock())
        if rep >= warm:
            for name, start, end in zip(pieces, marks, marks[1:]):
                totals[name] += end - start
    result = {name: 1e3 * total / repeats for name, total in totals.items()}
    result['update'] = sum(result[name] for name in pieces if name != 'act')
    looked = cache.lookups - lookups
    result['hit_rate'] = 1 - (cache.computed - computed) / looked if looked else None
    return result


def machine_limits(size_mb: int = 64, repeats: int = 20) -> dict:
    """Copy bandwidth (GB/s, read + write) and large float32 matmul rate (GFLOP/s) here."""
    source = torch.ones(size_mb * 2 ** 18)
    target = torch.empty_like(source)
    target.copy_(source)
    start = time.perf_counter()
    for _ in range(repeats):
        target.copy_(source)
    copy_s = (time.perf_counter() - start) / repeats
    left, right = torch.rand(1024, 1024), torch.rand(1024, 1024)
    torch.mm(left, right)
    start = time.perf_counter()
    for _ in range(repeats):
        torch.mm(left, right)
    mm_s = (time.perf_counter() - start) / repeats
    return {'copy_gb_per_s': 2 * source.numel() * 4 / copy_s / 1e9,
            'matmul_gflop_per_s': 2 * 1024 ** 3 / mm_s / 1e9}


# --- our agents ---------------------------------------------------------------------------
@contextlib.contextmanager
def counting_updates():
    """Count every ``QLearner.update`` call (both agents' only update) and time it."""
    from hrl_agent.learn import dqn
    original = dqn.QLearner.update
    counter = {'updates': 0, 'seconds': 0.0}

    def counted(learner, batch):
        start = time.perf_counter()
        try:
            return original(learner, batch)
        finally:
            counter['updates'] += 1
            counter['seconds'] += time.perf_counter() - start

    dqn.QLearner.update = counted
    try:
        yield counter
    finally:
        dqn.QLearner.update = original


def _window_rate(marks, warm_steps, window_steps, warm_cycles=None, window_cycles=None):
    """Steps/s, updates/s and the share of time in updates over the measured window.

    :param marks: (wall time, steps, updates, cycles, seconds inside updates) after each
        ``on_progress`` call, optionally followed by the process's CPU seconds and the target
        caches' (lookups, computed rows, target passes) summed over the learners.
    """
    if warm_cycles is None:
        start = next((m for m in marks if m[1] >= warm_steps), None)
        end = None if start is None else next(
            (m for m in marks if m[1] >= start[1] + window_steps), None)
    else:
        start = next((m for m in marks if m[3] >= warm_cycles), None)
        end = None if start is None else next(
            (m for m in marks if m[3] >= start[3] + window_cycles), None)
    if start is None or end is None or end[0] <= start[0]:
        raise RuntimeError('the run ended before the measurement window was complete')
    seconds = end[0] - start[0]
    updates = end[2] - start[2]
    update_s = end[4] - start[4]
    steps = end[1] - start[1]
    rate = {'steps_per_s': steps / seconds, 'updates_per_s': updates / seconds,
            'window_steps': steps, 'window_s': seconds, 'update_share': update_s / seconds,
            'ms_per_update': 1e3 * update_s / updates if updates else None,
            'ms_per_step_besides_updates': 1e3 * (seconds - update_s) / steps}
    if len(start) > 5:
        rate['cpu_share'] = (end[5] - start[5]) / seconds
    if len(start) > 6:
        lookups, computed, passes = (e - s for s, e in zip(start[6], end[6]))
        rate['target_cache'] = {
            'hit_rate': 1 - computed / lookups if lookups else None,
            'updates_with_target_pass': passes / updates if updates else None,
            'rows_per_target_pass': computed / passes if passes else None}
    return rate


def _learners(trainer) -> list:
    if trainer.kind == 'dqn':
        return [trainer.agent.q]
    return list(trainer.agent.subpolicies) + list(trainer.agent.masters.values())


def _cache_counters(trainer) -> tuple:
    caches = [learner.target_cache for learner in _learners(trainer)]
    return (sum(c.lookups for c in caches), sum(c.computed for c in caches),
            sum(c.passes for c in caches))


def bench_agent(agent: str, hparams: str, window_steps: int = 3000, cycles: int = 1,
                seed: int = 0, breakdown_repeats: int = 0, warm_steps: int = None,
                q_changes: dict = None) -> dict:
    """Train ``agent`` briefly on make_pancakes and measure the throughput after warm-up.

    :param breakdown_repeats: with the DQN, then time this many more updates piece by piece
        (``learner_breakdown``) on its buffer; 0 for none.
    :param warm_steps: with the DQN, the steps before the window (default: the set's
        ``learning_starts``).
    :param q_changes: with the DQN, fields of the set's ``q`` to change.
    """
    from hrl_agent.learn.config import load_hparams
    from hrl_agent.learn.trainers import build_trainer
    # the trainer applies its set's torch_threads; keep the thread count the caller chose
    hp = dataclasses.replace(load_hparams(hparams, agent=agent),
                             torch_threads=torch.get_num_threads())
    if q_changes:
        hp = dataclasses.replace(hp, q=dataclasses.replace(hp.q, **q_changes))
    with counting_updates() as counter:
        # no out_dir: checkpoints (saved after every unit when there is one) are not timed
        trainer = build_trainer(agent=agent, hparams=hp, tasks=[BENCH_TASK], seed=seed)
        marks = []

        def record(metrics):
            marks.append((time.perf_counter(), int(metrics['steps']), counter['updates'],
                          int(metrics.get('cycles', 0)), counter['seconds'],
                          time.process_time(), _cache_counters(trainer)))

        if agent == 'dqn':
            warm = hp.q.learning_starts if warm_steps is None else warm_steps
            trainer.run(max_steps=warm + window_steps + 2 * 1000, on_progress=record)
            result = _window_rate(marks, warm, window_steps)
        else:
            trainer.run(max_steps=(cycles + 1) * hp.collect_steps, on_progress=record)
            result = _window_rate(marks, 0, 0, warm_cycles=1, window_cycles=cycles)
    if agent == 'dqn' and breakdown_repeats:
        result['breakdown'] = learner_breakdown(trainer.agent.q, trainer.agent.buffer,
                                                hp.q.batch_size, breakdown_repeats, seed)
    result['thesis_steps_per_s'] = thesis_steps_per_second(agent)
    result['vs_thesis'] = result['steps_per_s'] / result['thesis_steps_per_s']
    return result


# --- Stable-Baselines3 -------------------------------------------------------------------
def load_sb3():
    """Return the ``stable_baselines3`` module, or ``None`` with a message when missing."""
    try:
        import stable_baselines3
    except ImportError:
        print('hrl_bench: stable-baselines3 is not installed, skipping its DQN '
              '(pip install --no-deps -r requirements-bench.txt)', file=sys.stderr)
        return None
    return stable_baselines3


def bench_sb3_dqn(sb3, q, window_steps: int = 3000, seed: int = 0) -> dict:
    """Stable-Baselines3's DQN with our DQN's hyperparameters on the same environment.

    :param q: the ``QLearnerConfig`` of our DQN (``load_hparams('thesis_dqn').q``). SB3 keeps
        its own Huber loss and gradient clipping at norm 10; its epsilon decays linearly.
    """
    import gymnasium

    import kitchen_sim  # noqa: F401  (registers KitchenSim-v0)
    from stable_baselines3.common.callbacks import BaseCallback

    warm = q.learning_starts + 1000
    total = warm + window_steps

    class Clock(BaseCallback):
        marks = {}

        def _on_step(self):
            if self.num_timesteps in (warm, total):
                self.marks[self.num_timesteps] = time.perf_counter()
            return True

    env = gymnasium.make('KitchenSim-v0', task=BENCH_TASK)
    model = sb3.DQN(
        'MlpPolicy', env, learning_rate=q.learning_rate, buffer_size=q.buffer_size,
        learning_starts=q.learning_starts, batch_size=q.batch_size, gamma=q.gamma,
        target_update_interval=q.target_update, train_freq=1, gradient_steps=1,
        exploration_initial_eps=q.eps_start, exploration_final_eps=q.eps_end,
        exploration_fraction=min(1.0, q.eps_decay / total),
        policy_kwargs={'net_arch': list(q.hidden_sizes)}, seed=seed, device='cpu', verbose=0)
    clock = Clock()
    model.learn(total_timesteps=total, callback=clock)
    seconds = clock.marks[total] - clock.marks[warm]
    return {'steps_per_s': window_steps / seconds, 'updates_per_s': window_steps / seconds,
            'window_steps': window_steps, 'window_s': seconds, 'version': sb3.__version__}


# --- report -------------------------------------------------------------------------------
def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as handle:
            cpu = next(line.split(':', 1)[1].strip() for line in handle
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return {'cpu': cpu, 'cores': os.cpu_count(), 'torch_threads': torch.get_num_threads(),
            'torch': torch.__version__, 'load_average': list(os.getloadavg())}


def format_report(report: dict) -> str:
    """The benchmark's table as text."""
    lines = [f'machine: {report["machine"]["cpu"]}, {report["machine"]["cores"]} cores, '
             f'torch {report["machine"]["torch"]} with {report["machine"]["torch_threads"]} '
             f'threads; load average {report["machine"]["load_average"]} before, '
             f'{report["load_after"]} after',
             f'{"agent":<12}{"env steps/s":>12}{"updates/s":>11}{"thesis":>9}{"x thesis":>10}'
             f'{"target":>8}{"ms/update":>11}{"in updates":>12}{"ms/step else":>14}'
             f'{"on cpu":>8}{"cache hits":>12}']
    for name, row in report['agents'].items():
        cache = row.get('target_cache') or {}
        hits = cache.get('hit_rate')
        lines.append(f'{name:<12}{row["steps_per_s"]:>12.0f}{row["updates_per_s"]:>11.0f}'
                     f'{row["thesis_steps_per_s"]:>9.0f}{row["vs_thesis"]:>10.2f}'
                     f'{TARGET_FACTORS[name]:>7.0f}x{row["ms_per_update"] or 0:>11.3f}'
                     f'{100 * row["update_share"]:>11.0f}%'
                     f'{row["ms_per_step_besides_updates"]:>14.3f}'
                     f'{100 * row.get("cpu_share", 0):>7.0f}%'
                     f'{"" if hits is None else f"{100 * hits:.1f}%":>12}')
    sb3 = report.get('sb3_dqn')
    if sb3:
        lines.append(f'{"sb3 dqn":<12}{sb3["steps_per_s"]:>12.0f}{sb3["updates_per_s"]:>11.0f}'
                     f'{"":>9}{"":>10}')
        if 'dqn' in report['agents']:
            ratio = report['agents']['dqn']['steps_per_s'] / sb3['steps_per_s']
            lines.append(f'dqn / sb3 dqn: {ratio:.2f} (target {TARGET_VS_SB3:.0f}x)')
    pieces = ('sample', 'target', 'forward', 'backward', 'optimizer')
    own = report['agents'].get('dqn', {}).get('breakdown')
    if own:
        hits = '' if own['hit_rate'] is None else f', cache hits {100 * own["hit_rate"]:.1f}%'
        lines.append(f'dqn agent\'s own update on its buffer, ms: update {own["update"]:.3f} = '
                     + ', '.join(f'{k} {own[k]:.3f}' for k in pieces)
                     + f'; act {own["act"]:.3f}{hits}')
    breakdown = report['breakdown']
    lines.append(f'autograd update of a {breakdown["hidden"]} MLP, batch '
                 f'{breakdown["batch_size"]} ({breakdown["parameters"]} parameters), ms:')
    for variant, times in breakdown['per_optimizer'].items():
        timed = ', '.join(f'{k} {times[k]:.3f}' for k in pieces)
        lines.append(f'  adam {variant:<8} update {times["update"]:.3f} = {timed}; '
                     f'act {times["act"]:.3f}; adam {times["optimizer_gb_per_s"]:.1f} GB/s, '
                     f'fwd+bwd {times["forward_backward_gflop_per_s"]:.1f} GFLOP/s')
    limits = report['limits']
    lines.append(f'this machine: copy {limits["copy_gb_per_s"]:.1f} GB/s, 1024x1024 matmul '
                 f'{limits["matmul_gflop_per_s"]:.1f} GFLOP/s')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Entry point of ``hrl_bench``."""
    parser = argparse.ArgumentParser(prog='hrl_bench', description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='smoke-sized: the smoke hyperparameters, short windows')
    parser.add_argument('--agents', nargs='+', choices=('dqn', 'hrl'), default=['dqn', 'hrl'])
    parser.add_argument('--dqn-window', type=int, default=3000,
                        help='DQN steps measured after warm-up (default 3000)')
    parser.add_argument('--hrl-cycles', type=int, default=1,
                        help='HRL cycles measured after the first (default 1)')
    parser.add_argument('--no-sb3', action='store_true', help='skip Stable-Baselines3')
    parser.add_argument('--repeats', type=int, default=300, help='updates per breakdown')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--torch-threads', type=int, default=0,
                        help='torch.set_num_threads for every measurement (0: torch default)')
    parser.add_argument('--json', metavar='PATH', help='also write the report as JSON here')
    args = parser.parse_args(argv)
    for name in ('dqn_window', 'hrl_cycles', 'repeats'):
        if getattr(args, name) < 1:
            parser.error(f'--{name.replace("_", "-")} must be at least 1')
    if args.torch_threads < 0:
        parser.error('--torch-threads must be >= 0')
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)

    from hrl_agent.learn.config import load_hparams
    sets = {'dqn': 'smoke' if args.quick else 'thesis_dqn',
            'hrl': 'smoke' if args.quick else 'thesis_hrl'}
    window = min(args.dqn_window, 300) if args.quick else args.dqn_window
    report = {'machine': machine(), 'quick': args.quick, 'agents': {}}
    for agent in args.agents:
        report['agents'][agent] = bench_agent(
            agent, sets[agent], window_steps=window, cycles=args.hrl_cycles, seed=args.seed,
            breakdown_repeats=min(args.repeats, 20) if args.quick else args.repeats)
        _note(f'{agent}: {report["agents"][agent]}')
    sb3 = None if (args.no_sb3 or args.quick) else load_sb3()
    if sb3 is not None:
        report['sb3_dqn'] = bench_sb3_dqn(sb3, load_hparams('thesis_dqn', agent='dqn').q,
                                          window_steps=window, seed=args.seed)
        _note(f'sb3 dqn: {report["sb3_dqn"]}')
    hidden = (64, 32) if args.quick else (1000, 500)
    repeats = min(args.repeats, 20) if args.quick else args.repeats
    report['breakdown'] = {'hidden': list(hidden), 'batch_size': 32, 'per_optimizer': {}}
    for variant in ('foreach', 'fused', 'single'):
        times = update_breakdown(hidden, capacity=10_000 if args.quick else 1_000_000,
                                 repeats=repeats, optimizer=variant, seed=args.seed)
        report['breakdown']['parameters'] = times['parameters']
        report['breakdown']['per_optimizer'][variant] = times
        _note(f'breakdown, adam {variant}: {times}')
    report['limits'] = machine_limits(size_mb=8 if args.quick else 64)
    report['load_after'] = list(os.getloadavg())
    print(format_report(report))
    if args.json:
        with open(args.json, 'w') as handle:
            json.dump(report, handle, indent=2)
    return 0


def _note(text):
    print(f'hrl_bench: {text}', file=sys.stderr, flush=True)


if __name__ == '__main__':
    sys.exit(main())
