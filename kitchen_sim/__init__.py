"""kitchen_sim: the household kitchen world of the lifelong HRL project.

Importing the package registers the Gymnasium environment ``KitchenSim-v0``.
"""

import gymnasium

from kitchen_sim.env import KitchenEnv
from kitchen_sim.planner import Planner
from kitchen_sim.world import World

__all__ = ['KitchenEnv', 'Planner', 'World']
__version__ = '0.1.0'

if 'KitchenSim-v0' not in gymnasium.registry:
    gymnasium.register(id='KitchenSim-v0', entry_point='kitchen_sim.env:KitchenEnv')
