"""Reading the project's YAML files safely and strictly.

``yaml.safe_load`` never runs code, but it keeps the last of two equal keys without a
word: a task or a hyperparameter written twice in one file would silently lose its first
definition. The loader here refuses duplicate keys (a YAML merge ``<<:`` still lets a
mapping override what it merges in) and names the file and line.
"""

import yaml


class _StrictLoader(yaml.SafeLoader):
    """``SafeLoader`` that refuses a key written twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                except TypeError:  # an unhashable key: the base class reports it
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        'while constructing a mapping', node.start_mark,
                        f'found duplicate key {key!r} on line {key_node.start_mark.line + 1} '
                        f'(first on line {seen[key].line + 1})',
                        key_node.start_mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep)


def read_yaml(path, what: str = ''):
    """The data of one YAML file; ValueError naming the file on bad YAML or a duplicate key.

    :param what: what the file is (``layout``, ``task file``...), put before its path.
    """
    prefix = f'{what} {path}' if what else str(path)
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.load(stream, Loader=_StrictLoader)  # noqa: S506  (a SafeLoader)
    except yaml.YAMLError as error:
        raise ValueError(f'{prefix}: malformed YAML: {error}') from None
