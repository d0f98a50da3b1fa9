"""Layouts: the shipped houses load as documented; broken ones are refused by name."""

import pytest
import yaml

from kitchen_sim import paths
from kitchen_sim.layout import Layout
from kitchen_sim.rules import Recipes
from kitchen_sim.world import World

LAYOUTS = sorted(p.stem for p in (paths.config_dir() / 'layouts').glob('*.yaml'))


def layout_data(name='compact_kitchen'):
    with open(paths.config_dir() / 'layouts' / f'{name}.yaml', encoding='utf-8') as stream:
        return yaml.safe_load(stream)


def test_both_layouts_are_shipped():
    assert {'compact_kitchen', 'open_house'} <= set(LAYOUTS)


@pytest.mark.parametrize('name', LAYOUTS)
def test_layout_is_a_closed_20_by_20_house_with_every_appliance(name):
    layout = Layout.load(name)
    assert (layout.width, layout.height) == (20, 20)
    assert layout.start in layout.reachable
    assert {'cabinet', 'pan_shelf', 'sink', 'stove'} <= layout.reachable_appliances()
    kinds = {k for row in layout.kinds for k in row}
    assert {'bed', 'sofa', 'bathtub', 'desk'} <= kinds  # the whole house is drawn


def test_open_house_connects_all_234_floor_cells():
    layout = Layout.load('open_house')
    floor = sum(k == 'floor' for row in layout.kinds for k in row)
    assert floor == len(layout.reachable) == 234
    assert layout.start == (8, 5)


def test_compact_kitchen_confines_the_robot_next_to_the_appliances():
    layout = Layout.load('compact_kitchen')
    assert len(layout.reachable) == 13
    assert layout.kitchen_cells() == sorted(layout.reachable, key=lambda c: (c[1], c[0]))
    for cell in layout.reachable:  # every cell is a work cell or one step from one
        near = [(cell[0] + dx, cell[1] + dy) for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0))]
        assert layout.adjacent[cell] or any(layout.adjacent.get(c) for c in near)


def test_adjacency_is_four_neighbourhood():
    layout = Layout.load('open_house')
    assert layout.adjacent[(3, 2)] == frozenset()  # (3,1) above is floor, not the cabinet
    assert layout.adjacent[(2, 2)] == {'cabinet'}
    assert layout.adjacent[(3, 1)] == {'cabinet', 'pan_shelf'}


def _broken(mutate):
    data = layout_data()
    mutate(data)
    return data


def _set_row(data, y, row):
    rows = data['grid'].rstrip('\n').split('\n')
    rows[y] = row
    data['grid'] = '\n'.join(rows) + '\n'


def _set_cell(data, x, y, char):
    rows = data['grid'].rstrip('\n').split('\n')
    _set_row(data, y, rows[y][:x] + char + rows[y][x + 1:])


BROKEN = {
    'not a mapping': (lambda d: d.clear() or d.update({'grid': 1}), 'legend'),
    'ragged grid': (lambda d: _set_row(d, 3, '#...'), 'different lengths'),
    'unknown legend char': (lambda d: _set_cell(d, 8, 2, '?'), "character '?'"),
    'unknown cell kind': (lambda d: d['legend'].update({'C': 'fridge'}), 'fridge'),
    'start on a wall': (lambda d: d.update(start=[0, 0]), 'not a floor cell'),
    'start outside': (lambda d: d.update(start=[40, 3]), 'outside the grid'),
    'start not integers': (lambda d: d.update(start=[1.5, 3]), 'start must be'),
    'floor on the outer edge': (lambda d: _set_cell(d, 8, 0, '.'), 'outer edge'),
    'unknown key': (lambda d: d.update(doors=[]), 'unknown keys'),
    'missing legend': (lambda d: d.pop('legend'), 'missing keys'),
    'multi-char legend key': (lambda d: d['legend'].update({'xx': 'floor'}), 'single character'),
    'kitchen rectangle empty': (lambda d: d.update(kitchen=[15, 15, 16, 16]), 'holds no'),
    'kitchen not a rectangle': (lambda d: d.update(kitchen=[1, 2]), 'kitchen must be'),
}


@pytest.mark.parametrize('case', sorted(BROKEN))
def test_broken_layout_is_refused_by_name(case, tmp_path):
    mutate, message = BROKEN[case]
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(_broken(mutate)))
    with pytest.raises(ValueError, match=message):
        Layout.load(path)


def test_yaml_syntax_error_is_a_value_error(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('grid: |\n  ###\n legend: [unclosed\n')
    with pytest.raises(ValueError, match='malformed YAML'):
        Layout.load(path)


def test_unknown_layout_name_lists_the_known_ones():
    with pytest.raises(ValueError, match='compact_kitchen'):
        Layout.load('no_such_house')
    with pytest.raises(ValueError, match='not found'):
        Layout.load('/nonexistent/house.yaml')


def test_appliance_a_rule_needs_must_be_reachable(tmp_path):
    data = layout_data()
    _set_row(data, 3, '######S......#...V.#')  # a wall cuts the stove's row off
    data['start'] = [1, 2]
    path = tmp_path / 'no_stove.yaml'
    path.write_text(yaml.safe_dump(data))
    layout = Layout.load(path)  # a valid house in itself ...
    assert 'stove' not in layout.reachable_appliances()
    with pytest.raises(ValueError, match=r"unreachable appliances \['stove'\]"):
        World(layout, Recipes.load())  # ... but not for these recipes
