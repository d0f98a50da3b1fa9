"""The declarative rule engine: recipes (action rules and task goals) loaded from YAML.

World facts are bits of one integer: the 22 observed flags first (observation order),
then the hidden facts a recipe file declares. A rule variant is compiled to masks, so
applying an action is a handful of integer operations.
"""

import dataclasses
import re

import yaml

from kitchen_sim import paths
from kitchen_sim.vocabulary import ACTION_NAMES, APPLIANCES, MAX_TASK_ID, MOVE_DELTAS, \
    OBSERVED_FACTS

_RECIPE_KEYS = {'version', 'hidden_facts', 'actions', 'tasks', 'fragments'}
_VARIANT_KEYS = {'at', 'requires', 'requires_any', 'unless', 'sets', 'transfer'}
_TASK_KEYS = {'id', 'goal', 'canonical', 'description'}
_NAME = re.compile(r'^[a-z][a-z0-9_]*$')
MOVE_ACTIONS = frozenset(int(a) for a in MOVE_DELTAS)


@dataclasses.dataclass(frozen=True)
class Variant:
    """One compiled way an action can apply."""

    appliance: str
    require_mask: int
    require_value: int
    any_mask: int
    transfers: tuple  # ((src_bit, dst_bit), ...)
    set_mask: int
    set_value: int
    unless_mask: int = 0
    unless_value: int = 0

    def matches(self, bits: int) -> bool:
        """Whether the fact preconditions hold (adjacency is checked by the caller)."""
        return ((bits & self.require_mask) == self.require_value
                and (self.any_mask == 0 or bits & self.any_mask != 0)
                and (self.unless_mask == 0 or bits & self.unless_mask != self.unless_value))

    def excludes(self, other: 'Variant') -> bool:
        """Whether no facts can match both variants.

        Either some fact is required true by one and false by the other, or one requires
        everything the other's ``unless`` names.
        """
        shared = self.require_mask & other.require_mask
        return ((self.require_value ^ other.require_value) & shared != 0
                or self._blocked_by(other) or other._blocked_by(self))

    def _blocked_by(self, other: 'Variant') -> bool:
        """Whether every state ``other`` requires falls under this variant's ``unless``."""
        return (self.unless_mask != 0
                and other.require_mask & self.unless_mask == self.unless_mask
                and other.require_value & self.unless_mask == self.unless_value)

    def writes(self) -> frozenset:
        """The literals (fact bit, value) this variant may write."""
        literals = set()
        for src, dst in self.transfers:
            literals |= {(src, False), (dst, True)}
        bit = 1
        while bit <= self.set_mask:
            if self.set_mask & bit:
                literals.add((bit, bool(self.set_value & bit)))
            bit <<= 1
        return frozenset(literals)

    def apply(self, bits: int) -> int:
        """Facts after the effects."""
        for src, dst in self.transfers:
            if bits & src:
                bits = (bits & ~src) | dst
        return (bits & ~self.set_mask) | self.set_value


@dataclasses.dataclass(frozen=True)
class Task:
    """A task: a name, an id (1..31, carried in the observation) and a goal over facts."""

    name: str
    id: int  # noqa: A003  (the task id of the observation, as in the thesis)
    goal_mask: int
    goal_value: int
    canonical: tuple  # ((appliance, (action, ...)), ...)
    description: str = ''

    def holds(self, bits: int) -> bool:
        """Whether the goal holds for these facts."""
        return (bits & self.goal_mask) == self.goal_value

    @property
    def canonical_actions(self) -> tuple:
        """The canonical non-move action indices, in order."""
        return tuple(ACTION_NAMES.index(a) for _, acts in self.canonical for a in acts)


DO_NOTHING = Task('do_nothing', 0, 0, 0, ())


@dataclasses.dataclass(frozen=True)
class Recipes:
    """Compiled rules for every action and the task registry."""

    facts: tuple
    variants: tuple  # per action index: tuple of Variant (empty for moves)
    tasks: tuple     # sorted by id, without do_nothing
    source: str = '<recipes>'

    @classmethod
    def load(cls, name_or_path='recipes', extra_tasks=None) -> 'Recipes':
        """Load a recipe file by bare name (from ``config/``) or path.

        :param extra_tasks: optional further task files (YAML with a ``tasks`` mapping) merged
            into the registry; a new chore is such a file.
        """
        path = paths.resolve_config_file(name_or_path)
        data = _read_yaml(path)
        for extra in extra_tasks or ():
            extra_path = paths.resolve_config_file(extra, 'tasks')
            extra_data = _read_yaml(extra_path)
            if not isinstance(extra_data, dict) or set(extra_data) - {'tasks', 'fragments'}:
                raise ValueError(f'task file {extra_path}: expected only `tasks` (and '
                                 '`fragments`) at top level')
            tasks = dict(data.get('tasks') or {})
            for name, spec in (extra_data.get('tasks') or {}).items():
                if name in tasks:
                    raise ValueError(f'task file {extra_path}: task {name!r} already defined')
                tasks[name] = spec
            data = dict(data, tasks=tasks)
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data, source='<recipes>') -> 'Recipes':
        """Compile and validate recipes from their YAML mapping."""
        def fail(message):
            raise ValueError(f'recipes {source}: {message}')

        if not isinstance(data, dict):
            fail('expected a mapping at top level')
        unknown = set(data) - _RECIPE_KEYS
        if unknown:
            fail(f'unknown keys {sorted(unknown)}')
        hidden = data.get('hidden_facts') or []
        if not isinstance(hidden, list) or not all(isinstance(h, str) for h in hidden):
            fail('hidden_facts must be a list of names')
        facts = OBSERVED_FACTS + tuple(hidden)
        duplicates = sorted({f for f in facts if facts.count(f) > 1})
        if duplicates:
            fail(f'facts declared twice: {duplicates}')
        bit = {name: 1 << i for i, name in enumerate(facts)}

        def fact_bit(name, where):
            if name not in bit:
                fail(f'{where}: unknown fact {name!r}')
            return bit[name]

        def assignment(mapping, where):
            if not isinstance(mapping, dict):
                fail(f'{where}: expected a mapping of fact: true/false')
            mask = value = 0
            for name, flag in mapping.items():
                if not isinstance(flag, bool):
                    fail(f'{where}: {name} must be true or false, got {flag!r}')
                b = fact_bit(name, where)
                mask |= b
                value |= b if flag else 0
            return mask, value

        actions = data.get('actions')
        if not isinstance(actions, dict):
            fail('actions must be a mapping from action name to a list of variants')
        variants = [()] * len(ACTION_NAMES)
        for name, specs in actions.items():
            if name not in ACTION_NAMES:
                fail(f'unknown action {name!r}')
            index = ACTION_NAMES.index(name)
            if index in MOVE_ACTIONS:
                fail(f'{name} is a move; moves are built in and take no rules')
            if not isinstance(specs, list) or not specs:
                fail(f'action {name}: expected a non-empty list of variants')
            compiled = []
            for n, spec in enumerate(specs):
                where = f'action {name} variant {n}'
                if not isinstance(spec, dict):
                    fail(f'{where}: expected a mapping')
                if set(spec) - _VARIANT_KEYS:
                    fail(f'{where}: unknown keys {sorted(set(spec) - _VARIANT_KEYS)}')
                if spec.get('at') not in APPLIANCES:
                    fail(f'{where}: `at` must be an appliance, one of {list(APPLIANCES)}')
                req_mask, req_value = assignment(spec.get('requires') or {}, where)
                unless_mask, unless_value = assignment(spec.get('unless') or {}, where)
                set_mask, set_value = assignment(spec.get('sets') or {}, where)
                any_names = spec.get('requires_any') or []
                if not isinstance(any_names, list):
                    fail(f'{where}: requires_any must be a list of facts')
                any_mask = 0
                for fact in any_names:
                    any_mask |= fact_bit(fact, where)
                transfer = spec.get('transfer') or {}
                if not isinstance(transfer, dict):
                    fail(f'{where}: transfer must be a mapping src_fact: dst_fact')
                transfers = []
                for src, dst in transfer.items():
                    if src == dst:
                        fail(f'{where}: transfer {src} -> {dst} onto itself')
                    transfers.append((fact_bit(src, where), fact_bit(dst, where)))
                if not set_mask and not transfers:
                    fail(f'{where}: has no effect (no sets, no transfer)')
                if (req_mask & set_mask) and (req_value & set_mask) == set_value \
                        and not transfers:
                    fail(f'{where}: contradictory: its effects are already required to hold,'
                         ' so it can never change the world')
                variant = Variant(spec['at'], req_mask, req_value, any_mask, tuple(transfers),
                                  set_mask, set_value, unless_mask, unless_value)
                if variant._blocked_by(variant):
                    fail(f'{where}: contradictory: it requires everything its `unless` names,'
                         ' so it can never apply')
                compiled.append(variant)
            for i, first in enumerate(compiled):
                for j in range(i + 1, len(compiled)):
                    # Different appliances are checked against the layout by World.
                    if first.appliance == compiled[j].appliance \
                            and not first.excludes(compiled[j]):
                        fail(f'action {name}: variants {i} and {j} can both match (no fact is '
                             'required true by one and false by the other, and neither '
                             "requires all of the other's `unless`)")
            variants[index] = tuple(compiled)

        raw_tasks = data.get('tasks')
        if not isinstance(raw_tasks, dict) or not raw_tasks:
            fail('tasks must be a non-empty mapping')
        settable = 0
        for per_action in variants:
            for v in per_action:
                settable |= v.set_value | sum(dst for _, dst in v.transfers)
        tasks, seen_ids = [], {}
        for name, spec in raw_tasks.items():
            where = f'task {name}'
            if not isinstance(name, str) or not _NAME.match(name) or name == DO_NOTHING.name:
                fail(f'task name {name!r} must be a lower_snake_case identifier '
                     f'other than {DO_NOTHING.name}')
            if not isinstance(spec, dict) or set(spec) - _TASK_KEYS:
                fail(f'{where}: expected a mapping with keys {sorted(_TASK_KEYS)}')
            task_id = spec.get('id')
            if not isinstance(task_id, int) or isinstance(task_id, bool) \
                    or not 1 <= task_id <= MAX_TASK_ID:
                fail(f'{where}: id must be an integer in 1..{MAX_TASK_ID}, got {task_id!r}')
            if task_id in seen_ids:
                fail(f'{where}: id {task_id} already used by {seen_ids[task_id]}')
            seen_ids[task_id] = name
            goal = spec.get('goal')
            if not goal:
                fail(f'{where}: goal must be a non-empty mapping of fact: true/false')
            goal_mask, goal_value = assignment(goal, where + ' goal')
            never = goal_value & ~settable
            if never:
                names = [f for f in facts if bit[f] & never]
                fail(f'{where}: unreachable goal: no rule ever makes {names} true')
            canonical = []
            for step in spec.get('canonical') or []:
                if (not isinstance(step, list) or len(step) != 2
                        or step[0] not in APPLIANCES or not isinstance(step[1], list)):
                    fail(f'{where}: canonical steps are [appliance, [action, ...]]')
                for act in step[1]:
                    if act not in ACTION_NAMES or ACTION_NAMES.index(act) in MOVE_ACTIONS:
                        fail(f'{where}: canonical action {act!r} is not a non-move action')
                canonical.append((step[0], tuple(step[1])))
            tasks.append(Task(name, task_id, goal_mask, goal_value, tuple(canonical),
                              str(spec.get('description', ''))))
        tasks.sort(key=lambda t: t.id)
        return cls(facts, tuple(variants), tuple(tasks), source)

    @property
    def appliances_used(self) -> frozenset:
        """Appliances that some rule needs the robot to stand next to."""
        return frozenset(v.appliance for per in self.variants for v in per)

    def hidden_dependencies(self, task: Task) -> tuple:
        """Hidden facts that can decide whether ``task`` completes, in declaration order.

        The closure of the goal's facts under "a variant that may write a fact in the set adds
        every fact it reads". A task with none is fully observable: every fact its success
        depends on is in the observation, so one-step bootstrapped values are well posed.
        """
        relevant, grown = task.goal_mask, True
        while grown:
            grown = False
            for per_action in self.variants:
                for v in per_action:
                    written = v.set_mask | sum(src | dst for src, dst in v.transfers)
                    reads = (v.require_mask | v.any_mask | v.unless_mask
                             | sum(src for src, _ in v.transfers))
                    if written & relevant and reads & ~relevant:
                        relevant |= reads
                        grown = True
        return tuple(f for i, f in enumerate(self.facts)
                     if i >= len(OBSERVED_FACTS) and relevant >> i & 1)

    def fact_mask(self, name: str) -> int:
        """The bit of one fact."""
        return 1 << self.facts.index(name)

    def task(self, name_or_id) -> Task:
        """Look a task up by name or id (0 is ``do_nothing``); ValueError if unknown."""
        if isinstance(name_or_id, bool):
            raise ValueError(f'unknown task {_shown(name_or_id)}')
        if hasattr(name_or_id, '__index__') and not isinstance(name_or_id, str):
            task_id = int(name_or_id)
            if task_id == 0:
                return DO_NOTHING
            for task in self.tasks:
                if task.id == task_id:
                    return task
        elif isinstance(name_or_id, str):
            if name_or_id == DO_NOTHING.name:
                return DO_NOTHING
            for task in self.tasks:
                if task.name == name_or_id:
                    return task
            if name_or_id.isdigit():
                return self.task(int(name_or_id))
        known = ', '.join(f'{t.id}={t.name}' for t in (DO_NOTHING,) + self.tasks)
        raise ValueError(f'unknown task {_shown(name_or_id)}; known: {known}')


def _shown(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a refusal need not echo 100 KB)."""
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


def _read_yaml(path):
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except yaml.YAMLError as error:
        raise ValueError(f'{path}: malformed YAML: {error}') from None
