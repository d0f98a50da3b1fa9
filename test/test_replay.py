"""Replay rings: storage, wrap-around, sampling, chunks, state."""

import numpy as np
import pytest

from hrl_agent.learn.replay import Batch, ReplayBuffer, TaskReplay


def fill(buffer, count, start=0):
    for i in range(start, start + count):
        buffer.add(np.full(3, i % 256), i % 29, float(i), np.full(3, (i + 1) % 256),
                   i % 2 == 0, option=i % 3)


def test_wrap_around_overwrites_oldest():
    buffer = ReplayBuffer(5, 3)
    fill(buffer, 4)
    assert (len(buffer), buffer.pos, buffer.full) == (4, 4, False)
    fill(buffer, 3, start=4)
    assert (len(buffer), buffer.pos, buffer.full, buffer.added) == (5, 2, True, 7)
    assert sorted(buffer.reward.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]
    assert buffer.obs.dtype == np.uint8


def test_sample_is_a_batch_from_stored_rows():
    buffer = ReplayBuffer(50, 3)
    fill(buffer, 20)
    batch = buffer.sample(16, np.random.default_rng(0))
    assert isinstance(batch, Batch)
    assert batch.obs.shape == (16, 3) and batch.reward.shape == (16,)
    assert set(batch.reward.tolist()) <= set(range(20))
    rows = batch.reward.astype(int)
    assert (batch.obs[:, 0] == rows).all() and (batch.terminated == (rows % 2 == 0)).all()


def test_sample_by_option_and_empty():
    buffer = ReplayBuffer(50, 3)
    rng = np.random.default_rng(1)
    assert buffer.sample(4, rng) is None
    fill(buffer, 20)
    assert (buffer.sample(30, rng, option=2).option == 2).all()
    assert buffer.sample(4, rng, option=7) is None


def test_recent_and_extend_rebuild_the_ring():
    source = ReplayBuffer(7, 3)
    copy = ReplayBuffer(7, 3)
    fill(source, 5)
    copy.extend(source.recent(5))
    fill(source, 6, start=5)
    copy.extend(source.recent(6))
    for name in ('obs', 'action', 'option', 'reward', 'next_obs', 'terminated'):
        assert np.array_equal(getattr(source, name), getattr(copy, name))
    assert (copy.pos, copy.full, copy.added) == (source.pos, source.full, source.added)
    with pytest.raises(ValueError):
        source.recent(8)


def test_state_round_trip_and_mismatch():
    buffer = ReplayBuffer(6, 3)
    fill(buffer, 9)
    other = ReplayBuffer(6, 3)
    other.load_state_dict(buffer.state_dict())
    assert np.array_equal(other.obs, buffer.obs) and other.pos == buffer.pos and other.full
    with pytest.raises(ValueError, match='capacity'):
        ReplayBuffer(5, 3).load_state_dict(buffer.state_dict())


def test_task_replay_is_per_task():
    replay = TaskReplay(4, 3)
    fill(replay[2], 3)
    assert len(replay[2]) == 3 and len(replay[5]) == 0 and replay.task_ids() == [2, 5]
