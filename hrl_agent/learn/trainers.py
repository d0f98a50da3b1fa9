"""``build_trainer``: a trainer for an agent.

The one entry point the command line, the ROS trainer node and the experiment runner use.
"""

from hrl_agent.learn.config import load_hparams, with_extra_tasks
from hrl_agent.learn.dqn_trainer import DQNTrainer
from hrl_agent.learn.hrl_trainer import HRLTrainer
from hrl_agent.learn.table_trainers import TableDQNTrainer, TableHRLTrainer
from kitchen_sim.world import World

TRAINERS = {'hrl': HRLTrainer, 'dqn': DQNTrainer, 'hrl_table': TableHRLTrainer,
            'dqn_table': TableDQNTrainer}


def build_trainer(agent: str, hparams, tasks, new_task: str | None = None, out_dir=None,
                  seed: int = 0, init_checkpoint=None, world: World | None = None,
                  resume: bool = False, extra_tasks=()):
    """Build a trainer.

    :param agent: 'hrl' (algorithms 2/3), 'dqn' (algorithm 4), or their tabular references
        'hrl_table' and 'dqn_table'.
    :param hparams: a config name (``thesis_hrl``), YAML path, mapping or config object.
    :param tasks: task names or ids trained on; with ``new_task``, the old tasks.
    :param new_task: the new task of a lifelong stage (HRL: algorithm 3; DQN: trains on
        ``tasks + [new_task]`` from the loaded model). Needs ``init_checkpoint``.
    :param out_dir: folder for checkpoints and the resolved config; None keeps nothing.
    :param seed: seeds every RNG of the run.
    :param init_checkpoint: checkpoint of the previous stage (sub-policies, masters and
        buffers for HRL; model and buffer for DQN).
    :param world: the world to train in (default: loaded from the config's layout).
    :param resume: continue from ``out_dir``'s checkpoint if there is one.
    :param extra_tasks: task files added to the set's ``env.extra_tasks`` (kept in the
        run's resolved config, so a resume finds them).
    """
    if agent not in TRAINERS:
        raise ValueError(f'agent must be one of {sorted(TRAINERS)}, got {agent!r}')
    config = load_hparams(hparams, agent)
    if extra_tasks:
        config = with_extra_tasks(config, extra_tasks)
    return TRAINERS[agent](config, tasks, new_task=new_task, out_dir=out_dir, seed=seed,
                           init_checkpoint=init_checkpoint, world=world, resume=resume)


def warm_up():
    """Do once what a process's first neural trainer would otherwise do while being built.

    torch's first optimizer imports its compiler front end, seconds of work (more on a busy
    machine). A caller that must answer quickly, the ROS trainer node, runs this on a spare
    thread when it starts, so that its first ``~/train`` is not kept waiting.
    """
    import torch
    torch.optim.Adam([torch.zeros(1, requires_grad=True)], fused=True)
