"""Animated greedy episodes (hrl_episode_gif)."""

from PIL import Image

from hrl_agent.lab import episode_gif
from hrl_agent.learn.trainers import build_trainer


def test_writes_one_gif_per_task_of_a_trained_hierarchy(tmp_path, capsys):
    trainer = build_trainer('hrl_table', 'hrl_table', ['clean_stove'], seed=0,
                            out_dir=tmp_path / 'run')
    trainer.run(max_steps=100000, stop_at_threshold=True)
    trainer.save()
    assert episode_gif.main([str(tmp_path / 'run'), '--out', str(tmp_path / 'gifs')]) == 0
    assert 'solved' in capsys.readouterr().out
    with Image.open(tmp_path / 'gifs' / 'clean_stove.gif') as gif:
        steps = trainer.evaluate(episodes=1)['mean_length']['clean_stove']
        assert gif.n_frames == steps + 1  # the start, then one frame per action


def test_a_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    assert episode_gif.main([str(tmp_path / 'none'), '--out', str(tmp_path)]) == 2
    assert 'hrl_episode_gif:' in capsys.readouterr().err
