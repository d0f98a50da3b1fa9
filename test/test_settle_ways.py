"""``settle_ways`` and ``path_margin_weight``: settled ways, stronger margin steps."""

import numpy as np
import pytest
from test_dqn import learner
from test_goal_walk import goal_set, know_the_way

from hrl_agent.learn.config import load_hparams
from hrl_agent.learn.metrics import greedy_episode
from hrl_agent.learn.replay import Batch
from hrl_agent.learn.trainers import build_trainer


def settle_set(**changes):
    """The goal walk imprinting each cycle's way, settled at its end.

    The smoke set's tiny networks take more rounds than the main ones: a higher cap.
    """
    switches = {'imprint_cycle_way': True, 'imprint_on_success': True, 'settle_ways': True,
                'path_margin_weight': 10.0, 'subpolicy_updates_per_step': 1,
                'master_updates_per_step': 1, 'collect_steps': 200, 'settle_max_updates': 5000}
    return goal_set(**{**switches, **changes})


@pytest.mark.parametrize('changes', [
    {'imprint_cycle_way': False, 'imprint_on_success': False},  # no way kept to settle
    {'settle_max_updates': 0}, {'path_margin_weight': 0.0}])
def test_bad_settings_are_refused_by_name(changes):
    name = next(iter(changes)) if 'imprint_cycle_way' not in changes else 'settle_ways'
    with pytest.raises(ValueError, match=name):
        load_hparams(settle_set(**changes), 'hrl')


def test_the_weight_scales_a_margin_steps_gradient():
    obs = np.array([[1, 0, 0, 1], [0, 1, 0, 0]], np.uint8)
    data = Batch(obs, np.zeros(2, np.uint8), np.zeros(2, np.uint8), np.zeros(2, np.float32),
                 obs, np.zeros(2, np.bool_))
    wanted = np.array([2, 0])
    grads = []
    for weight in (1.0, 10.0):
        q = learner(seed=3)
        assert q.fit_margin(data, wanted, 0.5, weight) > 0
        grads.append(next(q.online.parameters()).grad.clone())
    assert grads[0].abs().sum() > 0
    assert np.allclose(grads[1].numpy(), 10.0 * grads[0].numpy(), rtol=1e-5, atol=1e-7)


def walked_trainer(world, planner, config):
    """A make_tea trainer whose goal walk knows the planner's way; its first cycle run."""
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    task = world.recipes.task('make_tea')
    know_the_way(trainer, planner, task)
    trainer.goal_known.add(task.id)
    progress = []
    trainer.run(max_steps=1, on_progress=progress.append)
    return trainer, task, progress


def test_a_cycle_ends_with_its_way_leading_and_the_greedy_episode_on_it(world, planner):
    trainer, task, (progress,) = walked_trainer(world, planner, settle_set())
    way = trainer.imprinted_way
    assert way is not None
    assert 0 < progress['settle_rounds'] < trainer.config.settle_max_updates
    taken = []

    def act(obs, step=None):
        choice = trainer.greedy_act()(obs, step)
        taken.append(choice)
        return choice
    solved, length, _, _ = greedy_episode(world, task, act, world.initial_state(), 200)
    assert solved and length == len(way)
    assert [k for k, _ in taken] == way.option[:len(way)].tolist()  # the way's sub-policies
    assert [a for _, a in taken] == way.action[:len(way)].tolist()
    updates = [learner.updates for learner in trainer.agent.subpolicies]
    assert trainer._settle_ways(task) == 0  # settled: a second settling takes no step
    assert [learner.updates for learner in trainer.agent.subpolicies] == updates


def test_settling_stops_at_its_cap_and_is_off_without_the_switch(world, planner, monkeypatch):
    trainer, task, _ = walked_trainer(world, planner, settle_set(settle_max_updates=3))
    monkeypatch.setattr(trainer._updates, 'run', lambda jobs: [1.0] * len(jobs))
    assert trainer._settle_ways(task) == 3  # never leading: the cap ends it
    _, _, (progress,) = walked_trainer(world, planner, settle_set(settle_ways=False))
    assert 'settle_rounds' not in progress
