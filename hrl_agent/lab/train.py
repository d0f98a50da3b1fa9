r"""Command-line training of the HRL agent, the DQN baseline or their tabular references.

One run folder holds everything of a run: ``config.yaml`` (the resolved configuration: the
command's arguments and every hyperparameter), ``progress.csv`` and ``episodes.csv`` (see
:mod:`hrl_agent.lab.run_logging`), ``tensorboard/`` (event file), the trainer's checkpoint, and
``summary.json`` (steps and time to threshold, evaluation accuracy per task, optimality
ratio) once the run ends. ``--resume`` continues a run folder from its checkpoint; Ctrl-C
(SIGINT) or SIGTERM saves a checkpoint and exits with status 130.

Examples::

    hrl_train --agent dqn --tasks make_pancakes --hparams thesis_dqn --out runs/dqn_pancakes \
        --stop-at-threshold --max-steps 2e6
    hrl_train --agent hrl --tasks make_pasta make_tea --out runs/hrl_two
    hrl_train --agent hrl_table --tasks make_pasta make_tea --stop-at-threshold
    hrl_train --agent hrl --tasks make_pasta make_tea --new-task make_soup \
        --init-checkpoint runs/hrl_two/checkpoint.pt --out runs/hrl_soup
"""

import argparse
import dataclasses
import datetime
import json
import os
import signal
import sys
import threading

import yaml

from hrl_agent.learn.config import CONFIG_CLASSES

INTERRUPTED_EXIT = 130
SUMMARY_NAME = 'summary.json'
CONFIG_NAME = 'config.yaml'


class UsageError(Exception):
    """A bad flag value or input file, reported on stderr with exit status 2."""


def _step_count(text: str) -> int:
    """Parse a step count such as ``2000000`` or ``2e6``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not value.is_integer() or value < 1:
        raise argparse.ArgumentTypeError(f'must be a positive whole number, got {text!r}')
    return int(value)


def _non_negative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {value}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``hrl_train`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='hrl_train', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--agent', choices=tuple(CONFIG_CLASSES),
                        help='hierarchical agent (default), the flat DQN baseline, or their '
                             'tabular references hrl_table and dqn_table')
    parser.add_argument('--tasks', nargs='+', metavar='TASK',
                        help='tasks trained together (names or ids; default make_pancakes); '
                             'a task file (.yaml) stands for every task it defines')
    parser.add_argument('--task-file', action='append', default=[], metavar='FILE',
                        help='a file of new chores (YAML with `tasks`), added to the recipes '
                             '(env.extra_tasks); repeatable')
    parser.add_argument('--new-task', metavar='TASK',
                        help='learn one new task on top of --init-checkpoint (thesis '
                             'algorithm 3 for the HRL; lifelong DQN), keeping --tasks')
    parser.add_argument('--hparams', metavar='NAME_OR_PATH',
                        help='hyperparameter set: a name in config/hparams (thesis_hrl, '
                             'thesis_dqn, smoke) or a YAML file; default thesis_<agent> '
                             '(hrl, dqn) or <agent> (hrl_table, dqn_table)')
    parser.add_argument('--init-checkpoint', metavar='PATH',
                        help='checkpoint whose networks the run starts from')
    parser.add_argument('--out', '--out-dir', dest='out', metavar='DIR',
                        help='run folder (default runs/<agent>_<tasks>_<date-time>)')
    parser.add_argument('--seed', type=int, help='default 0')
    parser.add_argument('--max-steps', type=_step_count, metavar='N',
                        help='environment step budget (e.g. 2e6); default: the budget of the set')
    parser.add_argument('--resume', action='store_true',
                        help='continue the run folder --out from its checkpoint, with the '
                             'agent, tasks, hyperparameters and seed saved in its config.yaml')
    parser.add_argument('--stop-at-threshold', action='store_true',
                        help='stop once every task succeeds in rho of the last 100 episodes')
    parser.add_argument('--stop-at-greedy', action='store_true',
                        help='with --stop-at-threshold: stop only once greedy episodes solve '
                             'every task too (checked every 1,000 steps)')
    parser.add_argument('--end-cycle-at-threshold', action='store_true',
                        help="with --stop-at-threshold: a hierarchy's cycle ends its "
                             'collection at the episode that meets the threshold')
    parser.add_argument('--eval-episodes', type=_non_negative, default=100, metavar='N',
                        help='greedy evaluation episodes per task at the end (0: none)')
    parser.add_argument('--layout', metavar='NAME_OR_PATH',
                        help='house layout: a name in config/layouts (compact_kitchen, '
                             'open_house) or a YAML file; overrides env.layout of the set')
    parser.add_argument('--torch-threads', type=_non_negative, metavar='N',
                        help='torch intra-op threads (overrides torch_threads of the set; '
                             '0: the torch default); 1 is fastest on a busy 2-core machine')
    parser.add_argument('--no-tensorboard', action='store_true',
                        help='CSV logs only')
    parser.add_argument('--progress', choices=('auto', 'on', 'off'), default='auto',
                        help='progress bar: auto (only on a terminal), on, off')
    return parser


# Flags a resumed run takes from its config.yaml when the command line leaves them out.
RESUMED_FLAGS = ('agent', 'tasks', 'new_task', 'hparams', 'init_checkpoint', 'seed', 'layout')
DEFAULTS = {'agent': 'hrl', 'tasks': ['make_pancakes'], 'seed': 0}


def _fill_from_run(args):
    """For ``--resume``: take the saved run's flags and resolved hyperparameters."""
    if not args.out:
        raise UsageError('--resume needs --out (the run folder to continue)')
    path = os.path.join(args.out, CONFIG_NAME)
    if not os.path.isfile(path):
        raise UsageError(f'--resume: no run to continue in {args.out} ({CONFIG_NAME} missing)')
    try:
        with open(path) as handle:
            saved = yaml.safe_load(handle)
        saved_args, saved_hparams = saved['args'], saved['hparams']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
        raise UsageError(f'--resume: unreadable {path}: {error}') from None
    for name in RESUMED_FLAGS:
        if getattr(args, name) is None:
            setattr(args, name, saved_args.get(name))
    if args.hparams == saved_args.get('hparams'):
        args.hparams = saved_hparams


def _task_files(args) -> list:
    """Every task file of the run.

    ``args.tasks`` trades its file entries for the names of the tasks they define; a resumed
    run's saved ``env.extra_tasks`` count too.
    """
    from kitchen_sim.rules import Recipes
    # a path is kept absolute (a resumed run may start elsewhere); a bare name is looked up
    # in config/tasks
    files = [os.path.abspath(f) if os.path.exists(f) else f for f in args.task_file]
    if isinstance(args.hparams, dict):  # a resumed run's saved set
        files += list((args.hparams.get('env') or {}).get('extra_tasks') or ())
    tasks = []
    for task in args.tasks:
        if str(task).endswith(('.yaml', '.yml')):
            path = os.path.abspath(task)
            try:
                known = {t.name for t in Recipes.load().tasks}
                names = [t.name for t in Recipes.load(extra_tasks=[path]).tasks
                         if t.name not in known]
            except (OSError, ValueError) as error:
                raise UsageError(f'bad task file {task!r}: {error}') from None
            files.append(path)
            tasks += names
        else:
            tasks.append(task)
    args.tasks = tasks
    args.task_file = list(dict.fromkeys(files))
    return args.task_file


def _check_inputs(args):
    """Refuse bad tasks, files and flag combinations before any training starts."""
    from hrl_agent.learn import config
    from kitchen_sim.world import World
    for flag in ('stop_at_greedy', 'end_cycle_at_threshold'):
        if getattr(args, flag) and not args.stop_at_threshold:
            raise UsageError(f'--{flag.replace("_", "-")} needs --stop-at-threshold (it only '
                             'changes how the threshold stops the run)')
    if args.resume:
        _fill_from_run(args)
    for name, value in DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    files = _task_files(args)
    try:
        recipes = World.load(extra_tasks=files or None).recipes
    except (OSError, ValueError) as error:
        raise UsageError(f'bad task file: {error}') from None
    for task in args.tasks + ([args.new_task] if args.new_task else []):
        try:
            recipes.task(int(task) if str(task).isdigit() else task)
        except ValueError as error:
            raise UsageError(f'unknown task {task!r}: {error}') from None
    if args.new_task and args.new_task in args.tasks:
        raise UsageError(f'--new-task {args.new_task} is already in --tasks')
    if args.hparams is None:
        args.hparams = f'thesis_{args.agent}' if args.agent in ('hrl', 'dqn') else args.agent
    try:
        hparams = config.load_hparams(args.hparams, agent=args.agent)
    except (OSError, ValueError, TypeError, KeyError, yaml.YAMLError) as error:
        raise UsageError(f'bad hyperparameter set {args.hparams!r}: {error}') from None
    if files:
        hparams = config.with_extra_tasks(hparams, files)
    if args.torch_threads is not None and hasattr(hparams, 'torch_threads'):
        hparams = dataclasses.replace(hparams, torch_threads=args.torch_threads)
    if args.layout is not None:
        try:
            World.load(args.layout)
        except (OSError, ValueError) as error:
            raise UsageError(f'bad layout {args.layout!r}: {error}') from None
        hparams = dataclasses.replace(hparams, env=dataclasses.replace(hparams.env,
                                                                       layout=args.layout))
    if args.init_checkpoint:
        found = args.init_checkpoint
        if os.path.isdir(found):
            found = os.path.join(found, 'checkpoint.pt')
        if not os.path.isfile(found):
            raise UsageError(f'checkpoint not found: {found}')
    if args.new_task and not args.init_checkpoint and not args.resume:
        raise UsageError('--new-task needs --init-checkpoint (the agent that knows --tasks)')
    if not args.resume and args.out and os.path.exists(os.path.join(args.out, CONFIG_NAME)):
        raise UsageError(f'{args.out} already holds a run; use --resume or another --out')
    return hparams


def _default_out(args) -> str:
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    tasks = '+'.join(args.tasks + ([args.new_task] if args.new_task else []))
    return os.path.join('runs', f'{args.agent}_{tasks}_{stamp}')


def _resolved_config(args, hparams) -> dict:
    from hrl_agent.learn import config
    return {'command': ['hrl_train'] + sys.argv[1:],
            'args': {k: v for k, v in vars(args).items() if k != 'progress'},
            'hparams': config.to_dict(hparams)}


class _Progress:
    """tqdm bar over environment steps, showing success rates and epsilon."""

    def __init__(self, total, mode, initial=0):
        from tqdm import tqdm
        disable = {'auto': None, 'on': False, 'off': True}[mode]
        self.bar = tqdm(total=total, initial=initial, unit='step', dynamic_ncols=True,
                        disable=disable, mininterval=1.0, smoothing=0.05)

    def update(self, scalars):
        steps = int(scalars.get('time/steps', 0))
        self.bar.update(max(0, steps - self.bar.n))
        post = {k.rsplit('/', 1)[1][:12]: f'{v:.2f}' for k, v in scalars.items()
                if k.startswith('train/success_rate/')}
        for key, value in scalars.items():
            if key.startswith('train/epsilon/'):
                post['eps_' + key.rsplit('/', 1)[1][:3]] = f'{value:.3f}'
        self.bar.set_postfix(post, refresh=False)

    def close(self):
        self.bar.close()


def run(args) -> int:
    """Train as ``args`` say; return the exit status."""
    hparams = _check_inputs(args)
    from hrl_agent.lab.run_logging import RunLogger
    from hrl_agent.learn.trainers import build_trainer
    args.out = args.out or _default_out(args)
    os.makedirs(args.out, exist_ok=True)
    try:
        trainer = build_trainer(
            agent=args.agent, hparams=hparams, tasks=list(args.tasks),
            new_task=args.new_task, out_dir=args.out, seed=args.seed,
            init_checkpoint=args.init_checkpoint, resume=args.resume)
    except FileNotFoundError as error:
        raise UsageError(f'cannot start: {error}') from None
    except (ValueError, RuntimeError, KeyError, EOFError) as error:
        raise UsageError(f'cannot start from the given files: {error}') from None
    if not args.resume:
        with open(os.path.join(args.out, CONFIG_NAME), 'w') as handle:
            yaml.safe_dump(_resolved_config(args, hparams), handle, sort_keys=False)
    logger = RunLogger(args.out, tensorboard=not args.no_tensorboard)
    status = trainer.status()
    progress = _Progress(args.max_steps, args.progress, initial=int(status.get('steps', 0)))

    def on_progress(metrics):
        logger(metrics)
        progress.update(logger.latest)

    stop = threading.Event()

    def request_stop(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        trainer.run(max_steps=args.max_steps, stop_event=stop, on_progress=on_progress,
                    stop_at_threshold=args.stop_at_threshold,
                    stop_at_greedy=args.stop_at_greedy,
                    end_cycle_at_threshold=args.end_cycle_at_threshold)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        progress.close()
    if stop.is_set():
        logger.close()
        print(f'hrl_train: interrupted at step {trainer.status()["steps"]}; checkpoint '
              f'{trainer.save()}; continue with --resume --out {args.out}', file=sys.stderr)
        return INTERRUPTED_EXIT
    summary = _summary(trainer, args)
    logger.log_scalars({f'eval/accuracy/{t}': a for t, a in summary['accuracy'].items()},
                       int(summary['steps']))
    logger.close()
    with open(os.path.join(args.out, SUMMARY_NAME), 'w') as handle:
        json.dump(summary, handle, indent=2)
    print(json.dumps(summary, indent=2))
    return 0


def _summary(trainer, args) -> dict:
    """The run's outcome: the thesis's Time, Steps and Accuracy, and the optimality ratio.

    ``optimality_ratio`` is the greedy episode's length over the planner's optimal length
    (1.0 is optimal; None where the task was not solved); ``greedy_solved_steps``, with
    ``--stop-at-greedy``, the steps when greedy episodes first solved every task (else None).
    """
    status = trainer.status()
    evaluation = trainer.evaluate(episodes=args.eval_episodes) if args.eval_episodes else {}
    return {
        'agent': status['agent'],
        'tasks': status['tasks'],
        'new_task': status['new_task'],
        'steps': status['steps'],
        'episodes': status['episodes'],
        'wall_s': status['elapsed_s'],
        'threshold_reached': status['threshold_reached'],
        'steps_to_threshold': status['threshold_steps'],
        'time_to_threshold_s': status['threshold_time_s'],
        'greedy_solved_steps': status['greedy_solved_steps'],
        'success_rate_last_100': status['success_rate'],
        'evaluation_episodes': args.eval_episodes,
        'accuracy': evaluation.get('accuracy', {}),
        'optimality_ratio': evaluation.get('length_ratio', {}),
        'mean_length': evaluation.get('mean_length', {}),
        'optimal_length': evaluation.get('optimal_length', {}),
        'retention': evaluation.get('retention'),
    }


def main(argv=None) -> int:
    """Entry point of ``hrl_train``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return run(args)
    except UsageError as error:
        print(f'hrl_train: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
