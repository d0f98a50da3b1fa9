"""Sub-policy specialisation measures: information, switches, agreement; the command."""

import json
import math

import pytest

from hrl_agent.lab import specialisation as command
from hrl_agent.learn.specialisation import mutual_information, phase_of, specialisation
from hrl_agent.learn.trainers import build_trainer
from kitchen_sim import World


def test_mutual_information_of_known_distributions():
    assert mutual_information([]) == (0.0, 0.0)
    info, entropy = mutual_information([('a', 0), ('b', 1)] * 5)  # y is a function of x
    assert info == pytest.approx(1.0) and entropy == pytest.approx(1.0)
    info, entropy = mutual_information([('a', 0), ('a', 1), ('b', 0), ('b', 1)])
    assert info == pytest.approx(0.0) and entropy == pytest.approx(1.0)
    info, _ = mutual_information([(x, 0) for x in 'abcd'])  # one k: nothing to learn
    assert info == 0.0


class ScriptedPolicy:
    """k from the phase's goal progress (or always 0); actions from the pancake plan."""

    def __init__(self, world, task, by_phase, same_actions):
        from kitchen_sim.planner import Planner
        self.world, self.task, self.by_phase, self.same = world, task, by_phase, same_actions
        plan = Planner(world).plan(world.initial_state(), task)
        self.plan = {world.observe(state, task.id).tobytes(): action
                     for state, action in zip(plan.states, plan.actions)}
        self._phases = {world.observe(state, task.id).tobytes(): state for state in plan.states}
        self.num_subpolicies = 3

    def master_action(self, obs, step=None):
        if not self.by_phase:
            return 0
        state = self._phases[obs.tobytes()]
        return phase_of(self.world, self.task, state)[0] % 3

    def subpolicy_action(self, k, obs):
        action = self.plan[obs.tobytes()]
        return action if self.same or k == 0 else (action + 1 + k) % 29


@pytest.mark.parametrize('by_phase', [False, True])
def test_measures_of_scripted_hierarchies(by_phase):
    world = World.load()
    task = world.recipes.task('make_soup')
    policy = ScriptedPolicy(world, task, by_phase, same_actions=True)
    result = specialisation(world, policy, [task], episodes=3, random_start=False)['make_soup']
    assert result['solved'] == 3
    assert result['agreement'] == 1.0  # every sub-policy acts the same
    if by_phase:
        assert result['normalised_mi'] > 0.5 and result['switch_rate'] == 0.0
    else:
        assert result['normalised_mi'] == 0.0 and result['usage'][0] == 1.0


def test_command_measures_a_trained_run(tmp_path, capsys):
    trainer = build_trainer('hrl_table', 'hrl_table', ['make_pancakes'], seed=0,
                            out_dir=tmp_path / 'run')
    trainer.run(max_steps=100000, stop_at_threshold=True)
    trainer.save()
    out = tmp_path / 'spec.json'
    assert command.main(['--group', f'g={tmp_path / "run"}', '--out', str(out),
                         '--episodes', '2', '--markdown']) == 0
    data = json.loads(out.read_text())
    (row,) = data['summary']
    assert row['group'] == 'g' and row['task'] == 'make_pancakes' and row['solved'] == 2
    assert 0.0 <= row['normalised_mi'][0] <= 1.0 and not math.isnan(row['agreement'][0])
    assert '| g | make_pancakes | 1 | 2/2 |' in capsys.readouterr().out
