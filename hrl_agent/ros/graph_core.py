"""The agent's side of the graph, ROS-free.

Pairs observations with the master's choices, and loads policy checkpoints with errors a
node can report instead of crashing.
"""

import os


class ExecutorCore:
    """Pairs an observation with the master's choice for the same step.

    :param index: the one sub-policy this executor runs, or -1 for all of them
    """

    def __init__(self, index: int = -1):
        self.index = index
        self._obs = None     # (episode, step, obs)
        self._choice = None  # (episode, step, k)

    def hosts(self, k: int) -> bool:
        """Whether this executor runs sub-policy ``k``."""
        return self.index < 0 or k == self.index

    def on_observation(self, episode, step, obs):
        """Store an observation; ``(episode, step, k, obs)`` if its choice is already here."""
        self._obs = (episode, step, obs)
        return self._match()

    def on_choice(self, episode, step, k):
        """Store the master's choice; ``(episode, step, k, obs)`` if its observation is here."""
        if not self.hosts(k):
            return None
        self._choice = (episode, step, k)
        return self._match()

    def _match(self):
        if self._obs is None or self._choice is None \
                or self._obs[:2] != self._choice[:2]:
            return None
        episode, step, k = self._choice
        self._choice = None  # one action per choice; a re-sent choice is answered again
        return episode, step, k, self._obs[2]


def checked_checkpoint(path: str) -> str:
    """The checkpoint file; ValueError naming it if there is none.

    A run folder stands for its ``checkpoint.pt``, as in ``load_policy``.
    """
    if not path:
        raise ValueError('no checkpoint set (parameter checkpoint is empty)')
    if os.path.isdir(path) and os.path.isfile(os.path.join(path, 'checkpoint.pt')):
        return os.path.join(path, 'checkpoint.pt')
    if not os.path.isfile(path):
        raise ValueError(f'checkpoint {path!r} not found')
    return path


def load_checked(path: str, loader=None):
    """Load a policy checkpoint with ``loader`` (default ``hrl_agent.learn.policy.load_policy``).

    :raises ValueError: missing file, or a file the loader cannot read (reason included)
    """
    if loader is None:
        from hrl_agent.learn.policy import load_policy as loader
    path = checked_checkpoint(path)
    try:
        return loader(path)
    except ValueError:
        raise
    except Exception as error:  # a corrupt or foreign file: report, do not crash the node
        raise ValueError(f'cannot load checkpoint {path!r}: {type(error).__name__}: '
                         f'{error}') from None


def sim_task_meanings(payload: dict) -> dict:
    """Task id -> (name, goal facts) from the simulator's ``tasks`` message.

    :raises ValueError: a payload without well-formed task definitions
    """
    try:
        return {int(spec['id']): (name, dict(spec['goal']))
                for name, spec in payload['tasks'].items()}
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f'malformed task definitions: {error!r}') from None


def task_meaning_problem(sim_meanings: dict, policy, task_id: int) -> str | None:
    """Why ``policy`` must not act on ``task_id`` in this simulator, or None.

    A policy acts only on a task id that means what it meant in training: the same name and
    goal in the simulator's definitions as in the checkpoint's. Either side unknown (no
    definitions yet, an older checkpoint) is no objection.
    """
    definitions = getattr(policy, 'task_definitions', None) or {}
    trained = {int(spec['id']): (name, dict(spec['goal'])) for name, spec in definitions.items()}
    if task_id not in sim_meanings or task_id not in trained:
        return None
    if sim_meanings[task_id] != trained[task_id]:
        return (f'task id {task_id} is {sim_meanings[task_id][0]!r} in the simulator but was '
                f'{trained[task_id][0]!r} with another goal when the checkpoint was trained: '
                'not acting on it')
    return None
