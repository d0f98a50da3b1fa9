"""House layouts: a character grid plus a legend, loaded from YAML and validated."""

import collections
import dataclasses

from kitchen_sim import paths
from kitchen_sim.vocabulary import APPLIANCES, FLOOR, MOVE_DELTAS, WALL
from kitchen_sim.yaml_files import read_yaml

_LAYOUT_KEYS = {'name', 'grid', 'legend', 'start', 'kitchen'}


@dataclasses.dataclass(frozen=True)
class Layout:
    """A validated grid house.

    ``kinds[y][x]`` is ``'wall'``, ``'floor'`` or an appliance name. Only floor cells
    reachable from ``start`` can be visited; ``adjacent[(x, y)]`` lists the appliances a
    robot standing there can use.
    """

    name: str
    width: int
    height: int
    kinds: tuple
    start: tuple
    kitchen: tuple
    reachable: frozenset
    adjacent: dict

    @classmethod
    def load(cls, name_or_path='compact_kitchen') -> 'Layout':
        """Load a layout by bare name (from ``config/layouts``) or by file path."""
        path = paths.resolve_config_file(name_or_path, 'layouts')
        data = read_yaml(path, 'layout')
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data, source='<layout>') -> 'Layout':
        """Build and validate a layout from its YAML mapping."""
        def fail(message):
            raise ValueError(f'layout {source}: {message}')

        if not isinstance(data, dict):
            fail('expected a mapping at top level')
        unknown = set(data) - _LAYOUT_KEYS
        missing = {'grid', 'legend', 'start'} - set(data)
        if unknown:
            fail(f'unknown keys {sorted(unknown)}')
        if missing:
            fail(f'missing keys {sorted(missing)}')
        legend = data['legend']
        if not isinstance(legend, dict) or not legend:
            fail('legend must be a mapping from one character to a cell kind')
        for char, kind in legend.items():
            if not isinstance(char, str) or len(char) != 1:
                fail(f'legend key {char!r} is not a single character')
            if kind not in (WALL, FLOOR) + APPLIANCES:
                fail(f'legend {char!r}: unknown cell kind {kind!r}; '
                     f'known: {[WALL, FLOOR, *APPLIANCES]}')
        if not isinstance(data['grid'], str):
            fail('grid must be a multi-line string')
        rows = data['grid'].rstrip('\n').split('\n')
        width = len(rows[0])
        if any(len(row) != width for row in rows):
            fail('grid rows have different lengths')
        height = len(rows)
        if not (3 <= width <= 32 and 3 <= height <= 32):
            fail(f'grid is {width} x {height}; each side must be 3..32')
        kinds = []
        for y, row in enumerate(rows):
            for x, char in enumerate(row):
                if char not in legend:
                    fail(f'cell ({x}, {y}) has character {char!r} missing from the legend')
                edge = x in (0, width - 1) or y in (0, height - 1)
                if edge and legend[char] == FLOOR:
                    fail(f'floor cell ({x}, {y}) on the outer edge: the house must be closed')
            kinds.append(tuple(legend[c] for c in row))
        kinds = tuple(kinds)

        start = _cell(data['start'], 'start', fail)
        if not (0 <= start[0] < width and 0 <= start[1] < height):
            fail(f'start {start} outside the grid')
        if kinds[start[1]][start[0]] != FLOOR:
            fail(f'start {start} is not a floor cell')
        kitchen = data.get('kitchen', [0, 0, width - 1, height - 1])
        if (not isinstance(kitchen, list) or len(kitchen) != 4
                or not all(isinstance(v, int) for v in kitchen)):
            fail('kitchen must be [x_min, y_min, x_max, y_max]')
        reachable = _flood(kinds, start)
        adjacent = {}
        for (x, y) in reachable:
            near = {kinds[y + dy][x + dx] for dx, dy in MOVE_DELTAS.values()}
            adjacent[(x, y)] = frozenset(near - {WALL, FLOOR})
        layout = cls(str(data.get('name', source)), width, height, kinds, start,
                     tuple(kitchen), frozenset(reachable), adjacent)
        if not layout.kitchen_cells():
            fail(f'kitchen rectangle {kitchen} holds no reachable floor cell')
        return layout

    def is_floor(self, x: int, y: int) -> bool:
        """Whether (x, y) is a floor cell the robot can stand on."""
        return (x, y) in self.reachable

    def reachable_appliances(self) -> frozenset:
        """Appliances next to at least one reachable floor cell."""
        return frozenset().union(*self.adjacent.values())

    def kitchen_cells(self) -> list:
        """Reachable floor cells inside the kitchen rectangle, sorted by (y, x)."""
        x0, y0, x1, y1 = self.kitchen
        return sorted((c for c in self.reachable if x0 <= c[0] <= x1 and y0 <= c[1] <= y1),
                      key=lambda c: (c[1], c[0]))

    def shortest_moves(self, source: tuple) -> dict:
        """Breadth-first search over floor: {cell: (distance, previous cell)} from ``source``."""
        found = {source: (0, None)}
        queue = collections.deque([source])
        while queue:
            cell = queue.popleft()
            dist = found[cell][0]
            for dx, dy in MOVE_DELTAS.values():
                nxt = (cell[0] + dx, cell[1] + dy)
                if nxt in self.reachable and nxt not in found:
                    found[nxt] = (dist + 1, cell)
                    queue.append(nxt)
        return found


def _cell(value, what, fail):
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        fail(f'{what} must be [x, y] integers, got {value!r}')
    return (value[0], value[1])


def _flood(kinds, start):
    seen = {start}
    stack = [start]
    while stack:
        x, y = stack.pop()
        for dx, dy in MOVE_DELTAS.values():
            nxt = (x + dx, y + dy)
            if nxt not in seen and kinds[nxt[1]][nxt[0]] == FLOOR:
                seen.add(nxt)
                stack.append(nxt)
    return seen
