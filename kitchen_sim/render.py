"""Pictures of the house: an RGB array (one block of pixels per cell) and a text grid."""

import numpy as np

from kitchen_sim.vocabulary import FLOOR, WALL

CELL_PIXELS = 24
COLOURS = {
    WALL: (64, 64, 64), FLOOR: (255, 255, 255), 'cabinet': (139, 90, 43),
    'pan_shelf': (205, 133, 63), 'sink': (70, 130, 180), 'stove': (220, 20, 60),
    'dining_table': (160, 82, 45), 'sofa': (106, 90, 205), 'tv': (30, 30, 30),
    'armchair': (147, 112, 219), 'bathtub': (175, 238, 238), 'toilet': (240, 248, 255),
    'washbasin': (176, 224, 230), 'bed': (255, 182, 193), 'wardrobe': (128, 128, 0),
    'desk': (210, 180, 140),
}
UNREACHABLE_SHADE = 0.55  # floor out of the robot's reach is drawn darker
ROBOT = (0, 160, 0)
# What the robot holds, one colour each, drawn as small squares along the bottom wall.
HELD_COLOURS = {
    'has_tea': (85, 107, 47), 'has_soup_jar': (255, 99, 71), 'has_cleaning_cloth': (0, 191, 255),
    'has_cleaning_product': (186, 85, 211), 'has_pasta': (255, 228, 181),
    'has_sauce': (178, 34, 34), 'has_eggs': (255, 250, 205), 'has_milk': (248, 248, 255),
    'has_pancake_mix': (244, 164, 96), 'saucepan_in_hand': (192, 192, 192),
    'frying_pan_in_hand': (105, 105, 105),
}
SYMBOLS = {WALL: '#', FLOOR: '.', 'cabinet': 'C', 'pan_shelf': 'P', 'sink': 'S',
           'stove': 'T', 'dining_table': 'D', 'sofa': 'A', 'tv': 'V', 'armchair': 'E',
           'bathtub': 'H', 'toilet': 'W', 'washbasin': 'L', 'bed': 'B', 'wardrobe': 'R',
           'desk': 'N'}


def render_rgb(world, state: int) -> np.ndarray:
    """An (H*24, W*24, 3) uint8 image: furniture colours, robot, door/tap/fire, held items."""
    layout = world.layout
    size = CELL_PIXELS
    image = np.zeros((layout.height * size, layout.width * size, 3), dtype=np.uint8)
    facts = set(world.fact_names(state))
    for y, row in enumerate(layout.kinds):
        for x, kind in enumerate(row):
            colour = np.array(COLOURS[kind], dtype=float)
            if kind == FLOOR and (x, y) not in layout.reachable:
                colour *= UNREACHABLE_SHADE
            block = image[y * size:(y + 1) * size, x * size:(x + 1) * size]
            block[:] = colour.astype(np.uint8)
            block[0, :] = block[:, 0] = (200, 200, 200) if kind == FLOOR else block[0, 0]
            mark = None
            if kind == 'cabinet' and 'cabinet_door_open' in facts:
                mark = (255, 255, 0)
            elif kind == 'sink' and 'tap_open' in facts:
                mark = (0, 255, 255)
            elif kind == 'stove' and 'fire_on' in facts:
                mark = (255, 140, 0)
            if mark:
                block[size // 3: 2 * size // 3, size // 3: 2 * size // 3] = mark
    rx, ry = world.cell(state)
    yy, xx = np.mgrid[0:size, 0:size]
    disc = (xx - size / 2 + 0.5) ** 2 + (yy - size / 2 + 0.5) ** 2 <= (size * 0.4) ** 2
    image[ry * size:(ry + 1) * size, rx * size:(rx + 1) * size][disc] = ROBOT
    for i, name in enumerate(n for n in HELD_COLOURS if n in facts):
        x0 = 4 + i * 14
        image[-12:-2, x0:x0 + 10] = (255, 215, 0)  # a gold frame around each item
        image[-10:-4, x0 + 2:x0 + 8] = HELD_COLOURS[name]
    return image


def render_ansi(world, state: int, task_name: str = '') -> str:
    """The grid as text, the robot as ``@``, then the true facts."""
    rx, ry = world.cell(state)
    lines = []
    for y, row in enumerate(world.layout.kinds):
        lines.append(''.join('@' if (x, y) == (rx, ry) else SYMBOLS[k]
                             for x, k in enumerate(row)))
    lines.append(f'task: {task_name}  robot: ({rx}, {ry})')
    lines.append('facts: ' + (', '.join(world.fact_names(state)) or '-'))
    return '\n'.join(lines) + '\n'
