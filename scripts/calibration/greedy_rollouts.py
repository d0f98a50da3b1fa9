"""Greedy rollout of a DQN checkpoint, with its top Q-values, then success at several epsilons.

Usage, from the repository root: PYTHONPATH=. python scripts/calibration/greedy_rollouts.py
RUN_DIR_OR_CHECKPOINT [TASK]   (default make_pancakes)

Prints the greedy episode from the layout's start step by step (cell, true facts, chosen
action, the three best actions) until it solves the task or revisits a state, then the success
rate of 50 episodes of 1000 steps at epsilon 0, 0.1, 0.3, 0.5 and 0.8 (seed 0).
"""

import sys

import numpy as np

from hrl_agent.learn.policy import load_policy
from kitchen_sim import World
from kitchen_sim.vocabulary import ACTION_NAMES, NUM_ACTIONS


def main():
    """Trace the greedy episode, then roll out at several epsilons."""
    checkpoint = sys.argv[1]
    task_name = sys.argv[2] if len(sys.argv) > 2 else 'make_pancakes'
    q_network = load_policy(checkpoint).subpolicies[0]
    world = World.load()
    task = world.recipes.task(task_name)
    state, seen = world.initial_state(), {}
    for step in range(200):
        q = q_network(world.observe(state, task.id))
        action = int(q.argmax())
        best = [(ACTION_NAMES[a], round(float(q[a]), 2)) for a in np.argsort(-q)[:3]]
        print(step, world.cell(state), ','.join(world.fact_names(state)), '->',
              ACTION_NAMES[action], best)
        if state in seen:
            print('loops back to step', seen[state])
            break
        seen[state] = step
        state, _, _ = world.step(state, action)
        if task.holds(world.facts(state)):
            print('solved in', step + 1)
            break
    rng = np.random.default_rng(0)
    for eps in (0.0, 0.1, 0.3, 0.5, 0.8):
        solved = 0
        for _ in range(50):
            state = world.initial_state()
            for _ in range(1000):
                if rng.random() < eps:
                    action = int(rng.integers(NUM_ACTIONS))
                else:
                    action = int(q_network(world.observe(state, task.id)).argmax())
                state, _, _ = world.step(state, action)
                if task.holds(world.facts(state)):
                    solved += 1
                    break
        print(f'epsilon {eps}: success {solved / 50:.2f}')


if __name__ == '__main__':
    main()
