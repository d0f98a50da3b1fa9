"""``hrl_episode_gif``: an animated GIF of a greedy episode per task, with the active sub-policy.

Each frame is the rendered house (``kitchen_sim.render``) under a caption with the task,
the step and the sub-policy k the master chose, the robot's disc tinted by k. The policy is
any checkpoint ``load_policy`` reads (a run folder stands for its ``checkpoint.pt``); the
world comes from the run's ``hparams.yaml`` (layout and task files).

Example::

    hrl_episode_gif runs/experiments/main/hrl_table/seed0/4.1.6/train --out docs/episodes
"""

import argparse
import pathlib
import sys

import numpy as np

K_COLOURS = ((0, 160, 0), (30, 90, 220), (220, 120, 0), (170, 0, 170), (0, 170, 170))
CAPTION_PIXELS = 22


def episode_frames(world, policy, task, max_steps=200, scale=0.5):
    """(frames as PIL images, solved) of one greedy episode from the layout's start."""
    from PIL import Image, ImageDraw

    from kitchen_sim.render import CELL_PIXELS, render_rgb
    state = world.initial_state()
    frames, solved = [], False
    for step in range(max_steps + 1):
        obs = world.observe(state, task.id)
        k = policy.master_action(obs, step)
        rgb = render_rgb(world, state)
        x, y = world.cell(state)
        disc = rgb[y * CELL_PIXELS:(y + 1) * CELL_PIXELS, x * CELL_PIXELS:(x + 1) * CELL_PIXELS]
        disc[np.all(disc == (0, 160, 0), axis=-1)] = K_COLOURS[k % len(K_COLOURS)]
        image = Image.fromarray(rgb)
        size = (max(1, int(image.width * scale)), max(1, int(image.height * scale)))
        image = image.resize(size, Image.NEAREST)
        framed = Image.new('RGB', (image.width, image.height + CAPTION_PIXELS), (255, 255, 255))
        framed.paste(image, (0, CAPTION_PIXELS))
        caption = f'{task.name}  step {step}  sub-policy {k}' + ('  done' if solved else '')
        ImageDraw.Draw(framed).text((4, 5), caption, fill=K_COLOURS[k % len(K_COLOURS)])
        frames.append(framed)
        if solved:
            break
        state, _, _ = world.step(state, policy.subpolicy_action(k, obs))
        solved = task.holds(world.facts(state))
    return frames, solved


def main(argv=None) -> int:
    """Write one GIF per task of the checkpoint (or of ``--tasks``)."""
    parser = argparse.ArgumentParser(prog='hrl_episode_gif', description=__doc__.split('\n\n')[0])
    parser.add_argument('checkpoint', help='checkpoint file or run folder')
    parser.add_argument('--tasks', nargs='+', help='default: every task with a master')
    parser.add_argument('--out', required=True, help='folder for <task>.gif')
    parser.add_argument('--max-steps', type=int, default=200)
    parser.add_argument('--scale', type=float, default=0.5, help='image scale (default 0.5)')
    parser.add_argument('--frame-ms', type=int, default=200)
    args = parser.parse_args(argv)
    from hrl_agent.lab.stages import load_run, policy_tasks
    try:
        policy, world, _ = load_run(args.checkpoint)
        tasks = policy_tasks(policy, world, args.tasks)
    except (OSError, ValueError, KeyError) as error:
        print(f'hrl_episode_gif: {error}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for task in tasks:
        frames, solved = episode_frames(world, policy, task, args.max_steps, args.scale)
        target = out / f'{task.name}.gif'
        frames[0].save(target, save_all=True, append_images=frames[1:],
                       duration=args.frame_ms, loop=0, optimize=True)
        print(f'{target}: {len(frames) - 1} steps, {"solved" if solved else "not solved"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
