"""Cross-check: Stable-Baselines3's DQN with the thesis DQN settings on make_pancakes.

MSE loss and no gradient clipping (as table B.2 and ``thesis_dqn``), epsilon by eq. 2.16,
one update per step, target sync every 1000 steps, a 1000/500 MLP. Prints the success rate
over the last 100 training episodes every 10,000 steps. Needs ``requirements-bench.txt``.

Usage, from the repository root: PYTHONPATH=. python scripts/calibration/sb3_dqn.py [TOTAL_STEPS]
(default 2e6)
"""

import collections
import math
import sys
import time

import gymnasium
import numpy as np
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
import stable_baselines3.dqn.dqn as sb3_dqn
import torch

import kitchen_sim  # noqa: F401  (registers KitchenSim-v0)


class SuccessPrinter(BaseCallback):
    """Success over the last 100 training episodes (time-outs are failures)."""

    def _init_callback(self):
        self.results = collections.deque(maxlen=100)
        self.started = time.time()
        self.next_print = 10_000

    def _on_step(self):
        if self.locals['dones'][0]:
            truncated = self.locals['infos'][0].get('TimeLimit.truncated', False)
            self.results.append(0 if truncated else 1)
        if self.num_timesteps >= self.next_print:
            self.next_print += 10_000
            rate = np.mean(self.results) if self.results else 0.0
            print(f'{self.num_timesteps} eps {self.model.exploration_rate:.3f} episodes '
                  f'{len(self.results)} success_last_100 {rate:.2f} '
                  f'{time.time() - self.started:.0f} s', flush=True)
        return True


def main():
    """Train and print the success curve."""
    total = int(float(sys.argv[1])) if len(sys.argv) > 1 else 2_000_000
    torch.set_num_threads(1)
    sb3_dqn.F.smooth_l1_loss = torch.nn.functional.mse_loss  # eq. 2.19, not SB3's Huber
    env = gymnasium.make('KitchenSim-v0', task='make_pancakes')
    model = DQN('MlpPolicy', env, learning_rate=2.5e-4, buffer_size=1_000_000,
                learning_starts=1000, batch_size=32, gamma=0.85, target_update_interval=1000,
                train_freq=1, gradient_steps=1, max_grad_norm=1e9,
                policy_kwargs={'net_arch': [1000, 500]}, seed=0, device='cpu', verbose=0)
    # eq. 2.16 in environment steps; SB3 passes the fraction of training left
    model.exploration_schedule = \
        lambda left: 0.1 + 0.9 * math.exp(-(1 - left) * total / 5e5)
    model.learn(total_timesteps=total, callback=SuccessPrinter())


if __name__ == '__main__':
    main()
