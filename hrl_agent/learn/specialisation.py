"""Do the sub-policies specialise? Which k the master picks in which phase of a task.

A step's phase is where the task stands: how many of the goal's facts already hold, and
which appliances the robot is next to (its work cell; none while it walks). Over greedy
episodes this measures, per task:

- ``mutual_information_bits``: I(k; phase) of the (phase, k) pairs of every step, and
  ``normalised_mi`` = I / H(k) (1: the phase determines k; 0: k says nothing of the phase,
  which includes a master that always picks one k); ``shuffled_normalised_mi`` is the same of
  the same ks in a random order, the level a few steps per phase give by chance;
- ``switch_rate``: of consecutive steps in the same phase, the share where k changes (over
  every episode run);
- ``agreement``: of the distinct observations the episodes visit, the share where all K
  sub-policies' greedy actions are the same (1: they compute one function, whatever the
  master does).
"""

import collections
import math

import numpy as np


def phase_of(world, task, state: int) -> tuple:
    """(goal facts that hold, appliances next to the robot) of a state."""
    facts = world.facts(state)
    done = bin(~(facts ^ task.goal_value) & task.goal_mask).count('1')
    near = world.layout.adjacent.get(world.cell(state), 0)
    return done, near


def mutual_information(pairs) -> tuple:
    """(I(x; y) in bits, H(y) in bits) of a list of (x, y) pairs."""
    total = len(pairs)
    if not total:
        return 0.0, 0.0
    joint = collections.Counter(pairs)
    xs = collections.Counter(x for x, _ in pairs)
    ys = collections.Counter(y for _, y in pairs)
    info = sum(n / total * math.log2(n * total / (xs[x] * ys[y])) for (x, y), n in joint.items())
    entropy = -sum(n / total * math.log2(n / total) for n in ys.values())
    return max(0.0, info), entropy


def specialisation(world, policy, tasks, episodes: int = 20, max_steps: int = 1000,
                   random_start: bool = True, seed: int = 0) -> dict:
    """The measures above, per task, of a greedy hierarchical policy.

    :param policy: ``master_action(obs)``, ``subpolicy_action(k, obs)`` and
        ``num_subpolicies``, as ``hrl_agent.learn.policy.load_policy`` gives
    """
    rng = np.random.default_rng(seed)
    cells = world.layout.kitchen_cells()
    out = {}
    for task in tasks:
        runs, same_phase, switches, solved = set(), 0, 0, 0
        visited = {}
        for _ in range(episodes):
            start = cells[rng.integers(len(cells))] if random_start else None
            state = world.initial_state(start)
            previous = None
            run = []
            for step in range(max_steps):
                obs = world.observe(state, task.id)
                k = policy.master_action(obs, step)
                phase = phase_of(world, task, state)
                run.append((phase, k))
                if previous is not None and previous[0] == phase:
                    same_phase += 1
                    switches += previous[1] != k
                previous = (phase, k)
                visited.setdefault(obs.tobytes(), obs)
                state, _, _ = world.step(state, policy.subpolicy_action(k, obs))
                if task.holds(world.facts(state)):
                    solved += 1
                    break
            runs.add(tuple(run))
        # distinct episodes only: from the fixed start every greedy episode is the same one,
        # and copies would make the shuffled reference below look lower than chance
        pairs = [pair for run in sorted(runs) for pair in run]
        info, entropy = mutual_information(pairs)
        shuffled = [k for _, k in pairs]
        rng.shuffle(shuffled)
        chance, _ = mutual_information([(p, k) for (p, _), k in zip(pairs, shuffled)])
        agree = [len({policy.subpolicy_action(k, obs)
                      for k in range(policy.num_subpolicies)}) == 1 for obs in visited.values()]
        usage = np.bincount([k for _, k in pairs], minlength=policy.num_subpolicies)
        out[task.name] = {
            'episodes': episodes, 'distinct_episodes': len(runs), 'solved': solved,
            'steps': len(pairs),
            'phases': len({p for p, _ in pairs}),
            'mutual_information_bits': info, 'k_entropy_bits': entropy,
            'normalised_mi': info / entropy if entropy > 0 else 0.0,
            'shuffled_normalised_mi': chance / entropy if entropy > 0 else 0.0,
            'switch_rate': switches / same_phase if same_phase else 0.0,
            'agreement': float(np.mean(agree)) if agree else None,
            'states': len(visited),
            'usage': (usage / usage.sum()).tolist(),
        }
    return out
