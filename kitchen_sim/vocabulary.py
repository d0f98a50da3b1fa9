"""Names of everything in the kitchen world: actions, facts, observation indices, rewards.

This module is the single place that fixes the observation layout and the action order
(``shared/design/kitchen.md``); the rules that give actions their meaning are data
(``config/recipes.yaml``).
"""

import enum


class Action(enum.IntEnum):
    """The 29 primitive actions, in the order of the action space."""

    MOVE_UP = 0
    MOVE_DOWN = 1
    MOVE_LEFT = 2
    MOVE_RIGHT = 3
    OPEN_DOOR = 4
    CLOSE_DOOR = 5
    OPEN_TAP = 6
    CLOSE_TAP = 7
    FILL = 8
    ADD_AND_MIX = 9
    TURN_ON_FIRE = 10
    TURN_OFF_FIRE = 11
    HEAT_UP = 12
    DRAIN = 13
    SCRUB = 14
    RINSE_AND_DRY = 15
    GET_SAUCEPAN = 16
    GET_FRYING_PAN = 17
    GET_TEA = 18
    GET_SOUP_JAR = 19
    GET_PASTA = 20
    GET_SAUCE = 21
    GET_CLEANING_CLOTH = 22
    GET_CLEANING_PRODUCT = 23
    GET_EGGS = 24
    GET_MILK = 25
    GET_PANCAKE_MIX = 26
    WHISK = 27
    FLIP = 28


NUM_ACTIONS = len(Action)
ACTION_NAMES = tuple(a.name.lower() for a in Action)

# (dx, dy) of the four move actions; "up" is y - 1.
MOVE_DELTAS = {
    Action.MOVE_UP: (0, -1),
    Action.MOVE_DOWN: (0, 1),
    Action.MOVE_LEFT: (-1, 0),
    Action.MOVE_RIGHT: (1, 0),
}

# The 22 observable flags of thesis table 3.1, in observation order.
OBSERVED_FACTS = (
    'cabinet_door_open',
    'has_tea',
    'has_soup_jar',
    'has_cleaning_cloth',
    'has_cleaning_product',
    'has_pasta',
    'has_sauce',
    'has_eggs',
    'has_milk',
    'has_pancake_mix',
    'pasta_drained',
    'whisked',
    'rinsed',
    'item_cooked',
    'fire_on',
    'tap_open',
    'saucepan_in_hand',
    'frying_pan_in_hand',
    'saucepan_full',
    'heated_up',
    'has_boiling_water',
    'stove_cleaned',
)

# Observation layout: x, y, the 22 flags, then the task id in TASK_BITS bits (MSB first).
OBS_X = 0
OBS_Y = 1
OBS_FACTS_START = 2
TASK_BITS = 5
OBS_TASK_START = OBS_FACTS_START + len(OBSERVED_FACTS)
OBS_SIZE = OBS_TASK_START + TASK_BITS
MAX_TASK_ID = 2 ** TASK_BITS - 1

# Reward table (thesis table 3.3).
REWARD_MOVE = -0.1
REWARD_BUMP = -3.0
REWARD_INADEQUATE = -3.0
REWARD_ADEQUATE = 0.0
REWARD_TASK_DONE = 100.0

MAX_EPISODE_STEPS = 1000

# Cell kinds a layout may use besides appliances.
WALL = 'wall'
FLOOR = 'floor'

APPLIANCES = (
    'cabinet', 'pan_shelf', 'sink', 'stove', 'dining_table', 'sofa', 'tv', 'armchair',
    'bathtub', 'toilet', 'washbasin', 'bed', 'wardrobe', 'desk',
)
