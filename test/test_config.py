"""Hyperparameter loading: the thesis tables, number casting, refusals."""

import dataclasses

import pytest
import yaml

from hrl_agent.learn.config import DQNConfig, field_docs, from_dict, HRLConfig, load_hparams, \
    QLearnerConfig, to_dict
from kitchen_sim import paths


def test_thesis_hrl_is_table_b1():
    config = load_hparams('thesis_hrl', 'hrl')
    assert (config.cycles, config.collect_steps, config.remind_every) == (10000, 2000, 10)
    assert config.success_threshold == 0.75
    assert (config.master_updates, config.subpolicy_updates) == (500, 500)
    master, sub = config.master, config.subpolicy
    assert master.batch_size == sub.batch_size == 32
    assert (master.eps_start, master.eps_end, master.eps_decay) == (1.0, 0.1, 450.0)
    assert (sub.eps_start, sub.eps_end, sub.eps_decay) == (1.0, 0.1, 1e7)
    assert config.new_task_subpolicy_eps_decay == 5e5
    assert (master.gamma, sub.gamma) == (0.9, 0.9)
    assert (master.learning_rate, sub.learning_rate) == (1e-2, 2.5e-4)
    assert (master.buffer_size, sub.buffer_size) == (2000, 100000)
    assert (master.target_update, sub.target_update) == (20, 1000)
    assert master.hidden_sizes == sub.hidden_sizes == (1000, 500)
    assert isinstance(sub.buffer_size, int) and isinstance(config.cycles, int)


def test_thesis_dqn_is_table_b2():
    config = load_hparams('thesis_dqn', 'dqn')
    q = config.q
    assert config.episodes == 10000 and config.success_threshold == 0.75
    assert q.batch_size == 32 and (q.eps_start, q.eps_end, q.eps_decay) == (1.0, 0.1, 5e5)
    assert q.gamma == 0.85 and q.learning_rate == 2.5e-4 and q.target_update == 1000
    assert q.buffer_size == 1000000 and q.hidden_sizes == (1000, 500)
    assert config.updates_per_step == 1


def test_numbers_written_as_strings_are_cast_by_field_type():
    # PyYAML reads 1e6 and 1.0e6 as strings
    config = load_hparams({'agent': 'dqn', 'episodes': '1e4',
                           'q': {'buffer_size': '1.0e6', 'learning_rate': '2.5e-4',
                                 'eps_decay': '5e5', 'hidden_sizes': ['1e3', 500]}})
    assert config.episodes == 10000 and type(config.episodes) is int
    assert config.q.buffer_size == 1000000 and type(config.q.buffer_size) is int
    assert config.q.learning_rate == 2.5e-4 and config.q.eps_decay == 5e5
    assert config.q.hidden_sizes == (1000, 500)


def test_yaml_file_with_exponent_strings(tmp_path):
    path = tmp_path / 'h.yaml'
    path.write_text('agent: hrl\ncycles: 1e2\nsubpolicy:\n  buffer_size: 1e5\n')
    config = load_hparams(path)
    assert config.cycles == 100 and config.subpolicy.buffer_size == 100000


@pytest.mark.parametrize('data, key', [
    ({'agent': 'hrl', 'cycle': 3}, 'cycle'),
    ({'agent': 'hrl', 'master': {'lr': 1}}, 'lr'),
    ({'agent': 'hrl', 'cycles': 'many'}, 'cycles'),
    ({'agent': 'hrl', 'cycles': 2.5}, 'cycles'),
    ({'agent': 'hrl', 'cycles': 0}, 'cycles'),
    ({'agent': 'hrl', 'master': {'gamma': 1.5}}, 'gamma'),
    ({'agent': 'hrl', 'master': {'loss': 'l1'}}, 'loss'),
    ({'agent': 'hrl', 'reset_master_each_cycle': 'yes'}, 'reset_master_each_cycle'),
    ({'agent': 'dqn', 'q': {'buffer_size': 4, 'batch_size': 32}}, 'buffer_size'),
    ({'agent': 'dqn', 'q': [1, 2]}, 'q'),
    ({'agent': 'robot'}, 'agent'),
])
def test_bad_values_name_the_key(data, key):
    with pytest.raises(ValueError, match=key):
        load_hparams(data)


def test_agent_kind_must_agree():
    with pytest.raises(ValueError, match='agent'):
        load_hparams('thesis_dqn', 'hrl')


def test_smoke_file_has_one_section_per_agent():
    assert load_hparams('smoke', 'hrl').subpolicy.hidden_sizes == (16,)
    assert load_hparams('smoke', 'dqn').q.hidden_sizes == (16,)
    with pytest.raises(ValueError, match='sections'):
        load_hparams('smoke')


def test_round_trip_and_docs():
    for cls in (HRLConfig, DQNConfig, QLearnerConfig):
        config = cls()
        assert from_dict(cls, to_dict(config)) == config
        docs = field_docs(cls)
        assert set(docs) == {f.name for f in dataclasses.fields(cls)}
        assert all(docs.values())


def test_configs_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        HRLConfig().cycles = 3


def test_extra_tasks_are_a_list_of_names():
    config = load_hparams({'agent': 'dqn_table', 'env': {'extra_tasks': ['make_boiled_water']}})
    assert config.env.extra_tasks == ('make_boiled_water',)
    assert load_hparams('dqn_table', 'dqn_table').env.extra_tasks == ()
    with pytest.raises(ValueError, match='extra_tasks: expected a list of strings'):
        load_hparams({'agent': 'dqn_table', 'env': {'extra_tasks': 'make_boiled_water'}})


@pytest.mark.parametrize('path', sorted((paths.config_dir() / 'hparams').glob('*.yaml')),
                         ids=lambda path: path.stem)
def test_every_shipped_set_loads(path):
    data = yaml.safe_load(path.read_text())
    for agent in ([data['agent']] if 'agent' in data else list(data)):
        config = load_hparams(path.stem, agent)
        assert config.agent == agent
