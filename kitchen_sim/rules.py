"""The declarative rule engine: recipes (action rules and task goals) loaded from YAML.

World facts are bits of one integer: the 22 observed flags first (observation order),
then the hidden facts a recipe file declares. A rule variant is compiled to masks, so
applying an action is a handful of integer operations.
"""

import dataclasses
import os
import re

from kitchen_sim import paths
from kitchen_sim.vocabulary import ACTION_NAMES, APPLIANCES, MAX_TASK_ID, MOVE_DELTAS, \
    OBSERVED_FACTS
from kitchen_sim.yaml_files import read_yaml

_RECIPE_KEYS = {'version', 'hidden_facts', 'actions', 'tasks', 'fragments'}
_VARIANT_KEYS = {'at', 'requires', 'requires_any', 'unless', 'sets', 'transfer'}
_TASK_KEYS = {'id', 'goal', 'canonical', 'description'}
_TASK_FILE_KEYS = ('tasks', 'fragments')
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
    # a composite goal's parts as (mask, value): one per `all_of` entry, then its own facts;
    # empty for a plain goal. How it was written, not what it means: not compared.
    parts: tuple = dataclasses.field(default=(), compare=False)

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

        :param extra_tasks: further task files merged into the registry: names in
            ``config/tasks``, paths, or their already-read mappings (one of them alone is
            taken as a list of one). A task file holds ``tasks`` and may add ``fragments``;
            a new chore is such a file.
        """
        path = paths.resolve_config_file(name_or_path)
        data = read_yaml(path, 'recipes')
        if not isinstance(data, dict):
            raise ValueError(f'recipes {path}: expected a mapping at top level')
        origins = {}
        for section in _TASK_FILE_KEYS:
            for name in _section(data, section, f'recipes {path}'):
                origins[section, name] = f'recipes {path}'
        if isinstance(extra_tasks, (str, os.PathLike, dict)):
            extra_tasks = [extra_tasks]
        for extra in extra_tasks or ():
            if isinstance(extra, dict):
                extra_data, origin = extra, 'task definitions'
            else:
                extra_path = paths.resolve_config_file(extra, 'tasks')
                extra_data, origin = read_yaml(extra_path, 'task file'), f'task file {extra_path}'
            if not isinstance(extra_data, dict) or set(extra_data) - set(_TASK_FILE_KEYS):
                raise ValueError(f'{origin}: expected only `tasks` (and `fragments`) at top '
                                 'level')
            for section in _TASK_FILE_KEYS:
                merged = dict(_section(data, section, f'recipes {path}'))
                for name, spec in _section(extra_data, section, origin).items():
                    if name in merged:
                        raise ValueError(f'{origin}: {section[:-1]} {name!r} already defined '
                                         f'in {origins[section, name]}')
                    merged[name] = spec
                    origins[section, name] = origin
                data = dict(data, **{section: merged})
        return cls.from_dict(data, source=str(path), origins=origins)

    @classmethod
    def from_dict(cls, data, source='<recipes>', origins=None) -> 'Recipes':
        """Compile and validate recipes from their YAML mapping.

        :param origins: (``tasks`` or ``fragments``, name) -> the file it came from, so a
            task's error names the user's file (default: ``recipes <source>``).
        """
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
        fragments = data.get('fragments') or {}
        if not isinstance(fragments, dict):
            fail('fragments must be a mapping of name to goal facts')
        origins = origins or {}
        settable = 0
        for per_action in variants:
            for v in per_action:
                settable |= v.set_value | sum(dst for _, dst in v.transfers)
        goals = _GoalResolver(raw_tasks, fragments, origins, f'recipes {source}', bit)
        tasks, seen_ids = [], {}
        for name, spec in raw_tasks.items():
            origin = origins.get(('tasks', name), f'recipes {source}')

            def task_fail(message, name=name, origin=origin):
                raise ValueError(f'{origin}: task {name}: {message}')

            if not isinstance(name, str) or not _NAME.match(name) or name == DO_NOTHING.name:
                raise ValueError(f'{origin}: task name {_shown(name)} must be a '
                                 f'lower_snake_case identifier other than {DO_NOTHING.name}')
            if not isinstance(spec, dict) or set(spec) - _TASK_KEYS:
                unknown = sorted(set(spec) - _TASK_KEYS) if isinstance(spec, dict) else spec
                task_fail(f'expected a mapping with keys {sorted(_TASK_KEYS)}, got '
                          f'{_shown(unknown)}')
            task_id = spec.get('id')
            if not isinstance(task_id, int) or isinstance(task_id, bool) \
                    or not 1 <= task_id <= MAX_TASK_ID:
                task_fail(f'id must be an integer in 1..{MAX_TASK_ID}, got {_shown(task_id)}')
            if task_id in seen_ids:
                task_fail(f'id {task_id} already used by {seen_ids[task_id]}')
            seen_ids[task_id] = name
            goal_mask, goal_value = goals.task_goal(name)
            never = goal_value & ~settable
            if never:
                names = [f for f in facts if bit[f] & never]
                task_fail(f'unreachable goal: no rule ever makes {names} true')
            canonical = _canonical_steps(spec.get('canonical'), task_fail)
            _check_canonical(canonical, variants, goal_mask, goal_value, facts, task_fail)
            tasks.append(Task(name, task_id, goal_mask, goal_value, canonical,
                              str(spec.get('description', '')), goals.task_parts(name)))
        for name in fragments:
            goals.fragment_goal(name)  # a fragment no task uses is still checked
        tasks.sort(key=lambda t: t.id)
        return cls(facts, tuple(variants), tuple(tasks), source)

    def task_definitions(self, names=None) -> dict:
        """A task file's mapping (``{'tasks': ...}``) that defines these tasks again.

        Goals are written out fact by fact, so the mapping loads beside the shipped recipes
        with no fragment or other task in scope: checkpoints keep it, and a node rebuilds
        the registry a policy was trained with from it.
        """
        wanted = self.tasks if names is None else [self.task(n) for n in names]
        return {'tasks': {task.name: {
            'id': task.id,
            'goal': {fact: bool(task.goal_value >> i & 1) for i, fact in enumerate(self.facts)
                     if task.goal_mask >> i & 1},
            'canonical': [[appliance, list(actions)] for appliance, actions in task.canonical],
            'description': task.description} for task in wanted}}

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


def _section(data: dict, section: str, origin: str) -> dict:
    """``data[section]`` as a mapping (empty if absent); ValueError naming ``origin``."""
    entries = data.get(section) or {}
    if not isinstance(entries, dict):
        raise ValueError(f'{origin}: `{section}` must be a mapping of name to definition, '
                         f'got {_shown(entries)}')
    return entries


class _GoalResolver:
    """Goals as (mask, value): a goal's own facts and those of the goals its ``all_of`` names.

    ``all_of`` lists tasks (their goals) and fragments (named goal facts) from any loaded
    file; the parts must agree wherever they name the same fact.
    """

    def __init__(self, tasks, fragments, origins, default_origin, bits):
        self._specs = {('tasks', n): s.get('goal') if isinstance(s, dict) else None
                       for n, s in tasks.items()}
        self._specs.update({('fragments', n): s for n, s in fragments.items()})
        self._origins, self._default, self._bits = origins, default_origin, bits
        self._resolved = {}

    def task_goal(self, name) -> tuple:
        """(mask, value) of a task's goal."""
        return self._mask_value(self._literals(('tasks', name), ()))

    def task_parts(self, name) -> tuple:
        """(mask, value) of each ``all_of`` entry of a task's goal and of its own facts."""
        spec = self._specs['tasks', name]
        parts = [self._mask_value(self._literals(found, ()))
                 for part in spec.get('all_of', [])
                 for found in [('tasks', part) if ('tasks', part) in self._specs
                               else ('fragments', part)]]
        own = {f: (v, '') for f, v in spec.items() if f != 'all_of'}
        if parts and own:
            parts.append(self._mask_value(own))
        return tuple(parts)

    def fragment_goal(self, name) -> tuple:
        """(mask, value) of a fragment."""
        return self._mask_value(self._literals(('fragments', name), ()))

    def _mask_value(self, literals) -> tuple:
        mask = value = 0
        for fact, (flag, _) in literals.items():
            mask |= self._bits[fact]
            value |= self._bits[fact] if flag else 0
        return mask, value

    def _label(self, key) -> str:
        kind = 'task' if key[0] == 'tasks' else 'fragment'
        return f'{self._origins.get(key, self._default)}: {kind} {key[1]}'

    def _literals(self, key, stack) -> dict:
        """Map each fact of the goal to (value, the goal that asks for it)."""
        if key in self._resolved:
            return self._resolved[key]
        label = self._label(key)

        def fail(message):
            raise ValueError(f'{label}: {message}')

        if key in stack:
            cycle = ' -> '.join(k[1] for k in stack[stack.index(key):] + (key,))
            fail(f'all_of goes round in a circle: {cycle}')
        spec = self._specs[key]
        if not isinstance(spec, dict) or not spec:
            fail('goal must be a non-empty mapping of fact: true/false (and `all_of: [task '
                 f'or fragment, ...]`), got {_shown(spec)}')
        literals = {}

        def add(fact, flag, whence):
            if fact in literals and literals[fact][0] != flag:
                fail(f'contradictory goal: {fact} is {str(literals[fact][0]).lower()} in '
                     f'{literals[fact][1]} but {str(flag).lower()} in {whence}')
            literals.setdefault(fact, (flag, whence))

        parts = spec.get('all_of', [])
        if not isinstance(parts, list) or not all(isinstance(p, str) for p in parts):
            fail(f'all_of must be a list of task or fragment names, got {_shown(parts)}')
        for part in parts:
            found = [k for k in (('tasks', part), ('fragments', part)) if k in self._specs]
            if len(found) != 1:
                known = sorted(k[1] for k in self._specs)
                fail(f'all_of: {_shown(part)} is ' + (
                    'both a task and a fragment' if found else
                    f'no task or fragment; known: {known}'))
            for fact, (flag, _) in self._literals(found[0], stack + (key,)).items():
                add(fact, flag, part)
        for fact, flag in spec.items():
            if fact == 'all_of':
                continue
            if fact not in self._bits:
                fail(f'goal: unknown fact {_shown(fact)}; known facts: {list(self._bits)}')
            if not isinstance(flag, bool):
                fail(f'goal: {fact} must be true or false, got {_shown(flag)}')
            add(fact, flag, 'its own facts')
        self._resolved[key] = literals
        return literals


def _canonical_steps(raw, fail) -> tuple:
    """((appliance, (action, ...)), ...) from a task's ``canonical`` list."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        fail(f'canonical must be a list of [appliance, [action, ...]] steps, got {_shown(raw)}')
    steps = []
    for n, step in enumerate(raw):
        if not isinstance(step, list) or len(step) != 2 or not isinstance(step[1], list):
            fail(f'canonical step {n}: expected [appliance, [action, ...]], got {_shown(step)}')
        appliance, actions = step
        if appliance not in APPLIANCES:
            fail(f'canonical step {n}: unknown appliance {_shown(appliance)}; one of '
                 f'{list(APPLIANCES)}')
        for act in actions:
            if act not in ACTION_NAMES or ACTION_NAMES.index(act) in MOVE_ACTIONS:
                fail(f'canonical step {n}: action {_shown(act)} is not a non-move action')
        steps.append((appliance, tuple(actions)))
    return tuple(steps)


def _check_canonical(canonical, variants, goal_mask, goal_value, facts, fail):
    """Play a canonical sequence at the rule level from the start (every fact false).

    Every action must change the facts where its step says it stands, and the goal must
    hold at the end.
    """
    if not canonical:
        return
    bits = 0
    for n, (appliance, actions) in enumerate(canonical):
        for act in actions:
            index = ACTION_NAMES.index(act)
            match = next((v for v in variants[index]
                          if v.appliance == appliance and v.matches(bits)), None)
            if match is None or match.apply(bits) == bits:
                held = [f for i, f in enumerate(facts) if bits >> i & 1]
                fail(f'canonical step {n}: {act} at the {appliance} changes nothing when '
                     f'only {held} hold')
            bits = match.apply(bits)
    missing = (bits ^ goal_value) & goal_mask
    if missing:
        wrong = [f'{f}: {str(bool(goal_value >> i & 1)).lower()}'
                 for i, f in enumerate(facts) if missing >> i & 1]
        fail(f'the canonical sequence ends without the goal: {wrong} do not hold')


def _shown(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a refusal need not echo 100 KB)."""
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'
