"""Greedy inference from checkpoints for the ROS nodes."""

import numpy as np
import pytest

from hrl_agent.learn.config import load_hparams, to_dict
from hrl_agent.learn.policy import load_policy, task_id_of
from hrl_agent.learn.trainers import build_trainer


def trained(world, agent, tasks, **changes):
    config = to_dict(load_hparams('smoke', agent))
    config.update(changes)
    trainer = build_trainer(agent, config, tasks, world=world, seed=3)
    trainer.run()
    return trainer


def observations(world, task_id, count=40):
    rng = np.random.default_rng(0)
    state = world.initial_state()
    result = []
    for _ in range(count):
        result.append(world.observe(state, task_id))
        state = world.step(state, int(rng.integers(29)))[0]
    return result


def test_hrl_save_load_same_actions(world, tmp_path):
    trainer = trained(world, 'hrl', ['make_tea', 'clean_stove'], cycles=8)
    policy = load_policy(trainer.save(tmp_path / 'p.pt'))
    assert policy.num_subpolicies == 2 and policy.task_ids == [1, 2]
    act = trainer.greedy_act()
    for task_id in (1, 2):
        for obs in observations(world, task_id):
            k, a = policy.act(obs)
            assert (k, a) == act(obs)
            assert policy.master_action(obs) == k and policy.subpolicy_action(k, obs) == a
    with pytest.raises(ValueError, match='no master'):
        policy.master_action(world.observe(world.initial_state(), 3))
    with pytest.raises(ValueError, match='shape'):
        policy.act(np.zeros(5))
    with pytest.raises(ValueError, match='sub-policy'):
        policy.subpolicy_action(2, observations(world, 1, 1)[0])


def test_policy_from_run_folder(world, tmp_path):
    config = to_dict(load_hparams('smoke', 'hrl'))
    trainer = build_trainer('hrl', config, ['make_tea'], world=world, out_dir=tmp_path)
    trainer.run()
    policy = load_policy(tmp_path)
    obs = observations(world, 2, 1)[0]
    assert policy.act(obs) == trainer.greedy_act()(obs)


def test_dqn_checkpoint_is_a_one_subpolicy_hierarchy(world, tmp_path):
    trainer = trained(world, 'dqn', ['make_tea'])
    policy = load_policy(trainer.save(tmp_path / 'q.pt'))
    assert policy.num_subpolicies == 1 and policy.task_ids == [2]
    for obs in observations(world, 2):
        assert policy.act(obs) == trainer.greedy_act()(obs)
        assert policy.act(obs)[0] == 0


def test_task_id_of(world):
    for task_id in (0, 1, 6, 31):
        assert task_id_of(world.observe(world.initial_state(), task_id)) == task_id


def test_damaged_checkpoint_refused(tmp_path):
    path = tmp_path / 'x.pt'
    path.write_bytes(b'not a checkpoint')
    with pytest.raises(ValueError):
        load_policy(path)


@pytest.mark.parametrize('agent', ['hrl', 'dqn'])
def test_a_greedy_act_asks_its_networks_once_per_observation(world, agent, monkeypatch):
    trainer = trained(world, agent, ['make_tea'], **({'cycles': 4} if agent == 'hrl' else {}))
    learners = trainer.agent.subpolicies if agent == 'hrl' else [trainer.agent.q]
    asked = []
    for learner in learners:
        greedy = learner.greedy
        monkeypatch.setattr(learner, 'greedy', lambda obs_t, greedy=greedy: (
            asked.append(obs_t.numpy().tobytes()) or greedy(obs_t)))
    act = trainer.greedy_act()
    seen = observations(world, 2, 12)
    first = [act(obs) for obs in seen]
    assert len(asked) == len({obs.tobytes() for obs in seen})
    assert [act(obs) for obs in seen + seen[::-1]] == first + first[::-1]
    assert len(asked) == len({obs.tobytes() for obs in seen})  # nothing asked again
    fresh = trainer.greedy_act()
    assert [fresh(obs) for obs in seen] == first
    assert len(asked) == 2 * len({obs.tobytes() for obs in seen})  # a new act asks anew
