"""Checkpoint files: round trip, atomic writes, refusal of damaged or foreign files."""

import numpy as np
import pytest
import torch

from hrl_agent.learn import checkpoint
from hrl_agent.learn.config import load_hparams, to_dict
from hrl_agent.learn.trainers import build_trainer


def payload():
    return {'weights': torch.arange(6.0).reshape(2, 3), 'buffer': np.arange(10, dtype=np.uint8),
            'flags': np.array([True, False]), 'counters': {'steps': 12, 'name': 'x'},
            'optimizer': {'state': {0: {'step': torch.tensor(3.0)}}, 'groups': [{'lr': 0.1}]},
            'big': 2 ** 100, 'none': None}


def test_round_trip(tmp_path):
    path = checkpoint.save(tmp_path / 'c.pt', 'hrl', payload())
    loaded = checkpoint.load(path, 'hrl')
    assert torch.equal(loaded['weights'], payload()['weights'])
    assert loaded['buffer'].dtype == np.uint8 and loaded['buffer'].tolist() == list(range(10))
    assert loaded['flags'].tolist() == [True, False]
    assert loaded['counters'] == {'steps': 12, 'name': 'x'}
    assert loaded['optimizer']['state'][0]['step'].item() == 3.0
    assert loaded['big'] == 2 ** 100 and loaded['none'] is None
    assert [p.name for p in tmp_path.iterdir()] == ['c.pt']  # no temporary left behind


def test_overwrite_is_atomic_replace(tmp_path):
    path = tmp_path / 'c.pt'
    checkpoint.save(path, 'hrl', {'v': 1})
    checkpoint.save(path, 'hrl', {'v': 2})
    assert checkpoint.load(path)['v'] == 2


def test_truncated_file_refused(tmp_path):
    path = checkpoint.save(tmp_path / 'c.pt', 'dqn', payload())
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(ValueError, match='truncated or corrupted'):
        checkpoint.load(path)


def test_flipped_bytes_refused(tmp_path):
    path = checkpoint.save(tmp_path / 'c.pt', 'dqn', {'w': torch.zeros(4096)})
    data = bytearray(path.read_bytes())
    offsets = [i for i in range(len(data)) if data[i] == 0][len(data) // 4:][:1]
    data[offsets[0]] ^= 0xFF  # inside the zero tensor
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match='corrupted'):
        checkpoint.load(path)


def test_wrong_kind_and_foreign_files_refused(tmp_path):
    path = checkpoint.save(tmp_path / 'c.pt', 'hrl', {'v': 1})
    with pytest.raises(ValueError, match="expected 'dqn'"):
        checkpoint.load(path, 'dqn')
    foreign = tmp_path / 'f.pt'
    torch.save({'weights': torch.zeros(2)}, foreign)
    with pytest.raises(ValueError, match='not an'):
        checkpoint.load(foreign)
    with pytest.raises(ValueError, match='no such file'):
        checkpoint.load(tmp_path / 'missing.pt')
    with pytest.raises(TypeError):
        checkpoint.save(tmp_path / 'bad.pt', 'hrl', {'x': object()})


def test_trainer_checkpoint_corruption_is_a_value_error(world, tmp_path):
    config = to_dict(load_hparams('smoke', 'hrl'))
    config['cycles'] = 1
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    trainer.run()
    path = trainer.save(tmp_path / 'hrl.pt')
    data = path.read_bytes()
    path.write_bytes(data[:-100])
    with pytest.raises(ValueError):
        build_trainer('hrl', config, ['make_tea'], new_task='make_soup', init_checkpoint=path,
                      world=world)


def stage_checkpoint(world, tmp_path):
    config = to_dict(load_hparams('smoke', 'hrl'))
    config['cycles'] = 2
    trainer = build_trainer('hrl', config, ['make_tea'], world=world)
    trainer.run()
    return config, trainer.save(tmp_path / 'stage.pt')


@pytest.mark.parametrize('change, match', [
    (lambda p: p.update(obs_size=30), 'observation'),
    (lambda p: p['task_registry'].update(make_tea=9), 'make_tea'),
    (lambda p: p.update(agent='dqn'), "'dqn'"),
    (lambda p: p.pop('masters'), 'masters'),
    (lambda p: p['subpolicies'][0]['online'].update(
        {'0.weight': torch.zeros(3, 29)}), 'do not fit'),
])
def test_mismatched_checkpoints_refused(world, tmp_path, change, match):
    config, path = stage_checkpoint(world, tmp_path)
    payload = checkpoint.load(path)
    change(payload)
    checkpoint.save(path, 'hrl', payload)
    with pytest.raises(ValueError, match=match):
        build_trainer('hrl', config, ['make_tea'], new_task='make_soup', init_checkpoint=path,
                      world=world)


def test_other_network_sizes_refused(world, tmp_path):
    config, path = stage_checkpoint(world, tmp_path)
    config['subpolicy']['hidden_sizes'] = [32]
    with pytest.raises(ValueError, match='do not fit'):
        build_trainer('hrl', config, ['make_tea'], new_task='make_soup', init_checkpoint=path,
                      world=world)
