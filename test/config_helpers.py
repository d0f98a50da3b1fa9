"""Hyperparameter sets changed for a test: a set's mapping with some keys replaced."""

from hrl_agent.learn.config import load_hparams, to_dict


def changed_set(name: str, agent: str, base=None, **changes) -> dict:
    """Set ``name`` of ``agent`` as a mapping, ``base`` then ``changes`` applied.

    A mapping value updates that component (``master={'gamma': 0.5}``); any other replaces
    the field.
    """
    data = to_dict(load_hparams(name, agent))
    for source in (base or {}, changes):
        for key, value in source.items():
            if isinstance(value, dict):
                data[key].update(value)
            else:
                data[key] = value
    return data
