"""Read a launch file in a subset of the launch_ros YAML front end, without ROS's launch.

``ros2 launch`` (launch, launch_ros) is not installable here, yet the graph should be described
once, in a file that ``ros2 launch`` runs on a full ROS install. This module reads such a file
and returns the node processes it describes, the way ``ros2 launch`` would start them. Only a
subset of the front end is understood; anything else is refused with the key, the entity and
the line, never skipped:

* the document: ``launch:`` holding a list of entities, each a mapping with one key;
* ``arg``: ``name``, ``default``, ``description``, ``choice`` (a list of ``value:``; any other
  value is refused) (a launch argument; without a default it must be given);
* ``node``: ``pkg``, ``exec``, ``name``, ``namespace``, ``if`` / ``unless``, ``param`` (a list
  of ``from: FILE`` or ``name`` + ``value`` with an optional ``type`` of str, int, float or
  bool), ``remap`` (a list of ``from`` + ``to``);
* substitutions in any string: ``$(var NAME)``, ``$(find-pkg-share PACKAGE)`` (through the
  ament index), ``$(equals A B)`` and ``$(not-equals A B)`` (for conditions), nested, with
  arguments separated by spaces (no quoting).

Conditions are in the subset because they are how a launch file chooses between alternative
nodes (the simulated plant or the CAN vehicle); ``if`` / ``unless`` take what launch takes:
'true' / '1' or 'false' / '0' after substitution, case-insensitive; anything else is an error.
``equals`` compares as launch does: as booleans when both sides are boolean words, as numbers
when both parse as numbers, else as text.

Values follow launch_ros: a parameter value with substitutions and no ``type`` is typed by YAML
rules (``'200.0'`` a float, ``'true'`` a bool, ``''`` the empty string); with a ``type`` it is
converted to it. Namespaces are made absolute; names and namespaces are checked by ROS's rules.
Inline parameters become ``-p NAME:=VALUE`` (launch_ros writes them into a temporary parameter
file instead; the node sees the same values), files ``--params-file``, in their order, then the
remaps (``-r``), after ``-r __node:=NAME`` and ``-r __ns:=NS`` as launch_ros puts them.

No rclpy import: this is plain data handling (PyYAML and ament_index_python only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
import re
from typing import Any, Callable, Mapping, Sequence

import yaml

#: Keys each entity may have; nothing else is read.
ARG_KEYS = ('name', 'default', 'description', 'choice')
NODE_KEYS = ('pkg', 'exec', 'name', 'namespace', 'if', 'unless', 'param', 'remap')
PARAM_KEYS = ('from', 'name', 'value', 'type')
REMAP_KEYS = ('from', 'to')
PARAM_TYPES = ('str', 'int', 'float', 'bool')
SUBSTITUTIONS = ('var', 'find-pkg-share', 'equals', 'not-equals')

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


class LaunchFileError(ValueError):
    """The launch file is outside the subset, malformed, or its arguments do not fit."""


@dataclass(frozen=True)
class LaunchArgument:
    """One ``arg`` of the file."""

    name: str
    default: str | None
    description: str
    line: int
    choices: tuple[str, ...] = ()


@dataclass(frozen=True)
class LaunchNode:
    """One node process the file starts (after its condition held).

    :ivar parameters: in file order, each ('file', path) or ('param', name, value).
    """

    package: str
    executable: str
    name: str | None
    namespace: str
    parameters: tuple[tuple, ...] = ()
    remaps: tuple[tuple[str, str], ...] = ()
    line: int = 0

    @property
    def params_files(self) -> list[str]:
        return [p[1] for p in self.parameters if p[0] == 'file']

    @property
    def params(self) -> dict[str, Any]:
        """Inline parameters, name -> typed value (a later one of a name wins)."""
        return {p[1]: p[2] for p in self.parameters if p[0] == 'param'}

    @property
    def fully_qualified_name(self) -> str | None:
        if self.name is None:
            return None
        return qualify(self.name, self.namespace)

    def ros_args(self) -> list[str]:
        """``--ros-args ...`` for this node, as launch_ros orders them."""
        out = ['--ros-args']
        if self.name is not None:
            out += ['-r', f'__node:={self.name}']
        if self.namespace != '/':
            out += ['-r', f'__ns:={self.namespace}']
        for item in self.parameters:
            if item[0] == 'file':
                out += ['--params-file', item[1]]
            else:
                out += ['-p', f'{item[1]}:={format_value(item[2])}']
        for src, dst in self.remaps:
            out += ['-r', f'{src}:={dst}']
        return out


@dataclass
class LaunchDescription:
    """What a launch file declares: its arguments and its nodes (conditions unevaluated)."""

    path: str
    arguments: list[LaunchArgument] = field(default_factory=list)
    nodes: list[tuple[int, dict]] = field(default_factory=list)   # (line, raw node entry)


# ------------------------------------------------------------------ names

def validate_node_name(name: str) -> str:
    """Return ``name`` if it is a valid ROS node name, else raise LaunchFileError."""
    if not _TOKEN.match(name or ''):
        raise LaunchFileError(f'{name!r} is not a valid node name (letters, digits and _, not '
                              'starting with a digit)')
    return name


def normalize_namespace(namespace: str | None) -> str:
    """The absolute form of a namespace ('' and None are the root '/'), checked by ROS rules.

    :raises LaunchFileError: a token that is not letters, digits and _ (or starts with a
        digit), an empty token ('//'), or a ``~``.
    """
    ns = (namespace or '').strip()
    if ns in ('', '/'):
        return '/'
    if not ns.startswith('/'):
        ns = '/' + ns
    if ns.endswith('/'):
        ns = ns[:-1]
    for token in ns[1:].split('/'):
        if not _TOKEN.match(token):
            raise LaunchFileError(
                f'namespace {namespace!r}: {token!r} is not a valid name token (letters, '
                'digits and _, not starting with a digit; no empty token)')
    if len(ns) > 200:
        raise LaunchFileError(f'namespace {namespace!r} is longer than 200 characters')
    return ns


def qualify(name: str, namespace: str) -> str:
    """The fully qualified form of a topic, service or node name under a namespace.

    Absolute names stay as they are (``/clock``, ``/diagnostics``); a relative name gets the
    namespace in front (``wheel_states`` under ``/car1`` is ``/car1/wheel_states``).
    """
    if name.startswith('/'):
        return name
    ns = normalize_namespace(namespace)
    return ('' if ns == '/' else ns) + '/' + name


# ------------------------------------------------------------------ values

def format_value(value: Any) -> str:
    """A parameter value as the text of ``-p NAME:=TEXT`` (which ROS reads as YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_value(v) for v in value) + ']'
    text = str(value)
    try:
        plain = yaml.safe_load(text) == text
    except yaml.YAMLError:
        plain = False
    if plain and text.strip() == text:
        return text
    return "'" + text.replace("'", "''") + "'"   # YAML single-quoted: '' for an empty string


def _yaml_typed(text: str, where: str) -> Any:
    if text == '':
        return ''
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise LaunchFileError(f'{where}: {text!r} is not a YAML value ({err})') from None
    if value is None:
        return text
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list) and value and all(type(v) is type(value[0]) for v in value) \
            and isinstance(value[0], (bool, int, float, str)):
        return value
    raise LaunchFileError(f'{where}: {text!r} is neither a scalar nor a list of one type')


def convert(text: str, type_name: str | None, where: str) -> Any:
    """A substituted parameter text as its value: by YAML rules, or as ``type_name``."""
    if type_name is None:
        return _yaml_typed(text, where)
    if type_name == 'str':
        return text
    if type_name in ('int', 'float'):
        try:
            return int(text) if type_name == 'int' else float(text)
        except ValueError:
            raise LaunchFileError(f'{where}: {text!r} is not a {type_name}') from None
    word = {'1': 'true', '0': 'false'}.get(text, text)
    value = _yaml_typed(word, where)
    if not isinstance(value, bool):
        raise LaunchFileError(f'{where}: {text!r} is not a bool (true/false/1/0)')
    return value


def _is_bool_word(text: str) -> bool:
    return text.lower() in ('true', 'false', '1', '0')


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def equals(left: str, right: str) -> bool:
    """``$(equals LEFT RIGHT)`` as launch evaluates it."""
    if _is_bool_word(left) and _is_bool_word(right):
        return (left.lower() in ('true', '1')) == (right.lower() in ('true', '1'))
    if _is_number(left) and _is_number(right):
        return math.isclose(float(left), float(right))
    return left == right


def condition(text: str, where: str) -> bool:
    """An ``if`` / ``unless`` value after substitution: 'true'/'1' or 'false'/'0'."""
    word = text.strip().lower()
    if word in ('true', '1'):
        return True
    if word in ('false', '0'):
        return False
    raise LaunchFileError(f"{where}: condition {text!r} is not one of 'true', '1', 'false', "
                          "'0'")


# ------------------------------------------------------------------ substitutions

def _find_share(package: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return get_package_share_directory(package)
    except PackageNotFoundError:
        raise LaunchFileError(f'$(find-pkg-share {package}): package not found on '
                              'AMENT_PREFIX_PATH (run scripts/setup.sh, source '
                              'scripts/env.sh)') from None


class _Substituter:
    """Expands ``$(...)`` in a string with the launch arguments."""

    def __init__(self, values: Mapping[str, str],
                 find_share: Callable[[str], str] = _find_share) -> None:
        self.values = values
        self.find_share = find_share

    def expand(self, text: str, where: str) -> str:
        out, pos = self._text(text, 0, where, top=True)
        return out

    def _text(self, text: str, pos: int, where: str, top: bool) -> tuple[str, int]:
        """Expand from pos up to the end (top) or an unnested ')' / space (an argument)."""
        parts: list[str] = []
        while pos < len(text):
            if text.startswith('$(', pos):
                value, pos = self._substitution(text, pos + 2, where)
                parts.append(value)
                continue
            ch = text[pos]
            if not top and (ch == ')' or ch.isspace()):
                break
            parts.append(ch)
            pos += 1
        return ''.join(parts), pos

    def _substitution(self, text: str, pos: int, where: str) -> tuple[str, int]:
        m = re.compile(r'[a-z][a-z-]*').match(text, pos)
        if m is None:
            raise LaunchFileError(f'{where}: a substitution must start with its name: '
                                  f'{text!r}')
        kind, pos = m.group(0), m.end()
        args: list[str] = []
        while True:
            while pos < len(text) and text[pos].isspace():
                pos += 1
            if pos >= len(text):
                raise LaunchFileError(f'{where}: $({kind} ... is not closed: {text!r}')
            if text[pos] == ')':
                pos += 1
                break
            arg, pos = self._text(text, pos, where, top=False)
            args.append(arg)
        return self._apply(kind, args, where), pos

    def _apply(self, kind: str, args: list[str], where: str) -> str:
        if kind not in SUBSTITUTIONS:
            raise LaunchFileError(f'{where}: substitution $({kind} ...) is outside the subset '
                                  f'({", ".join(SUBSTITUTIONS)})')
        want = {'var': 1, 'find-pkg-share': 1, 'equals': 2, 'not-equals': 2}[kind]
        if len(args) != want:
            raise LaunchFileError(f'{where}: $({kind} ...) takes {want} argument(s), got '
                                  f'{len(args)}: {args}')
        if kind == 'var':
            if args[0] not in self.values:
                raise LaunchFileError(f'{where}: $(var {args[0]}): no launch argument of that '
                                      'name is declared before this point')
            return self.values[args[0]]
        if kind == 'find-pkg-share':
            return self.find_share(args[0])
        same = equals(args[0], args[1])
        return str(same if kind == 'equals' else not same).lower()


# ------------------------------------------------------------------ reading the file

@dataclass
class _Item:
    """A YAML value with the line it starts on (1-based)."""

    value: Any
    line: int


def _wrap(node: yaml.Node, where: str) -> _Item:
    """Composed YAML -> plain values, each mapping/list entry an _Item with its line."""
    line = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Item] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise LaunchFileError(f'{where}:{key_node.start_mark.line + 1}: a key must be '
                                      'a plain string')
            key = key_node.value
            if key in out:
                raise LaunchFileError(f'{where}:{key_node.start_mark.line + 1}: key {key!r} '
                                      'given twice')
            out[key] = _wrap(value_node, where)
            out[key].line = key_node.start_mark.line + 1
        return _Item(out, line)
    if isinstance(node, yaml.SequenceNode):
        return _Item([_wrap(v, where) for v in node.value], line)
    loader = yaml.SafeLoader('')
    try:
        return _Item(loader.construct_object(node, deep=True), line)
    finally:
        loader.dispose()


def _check_keys(entry: dict, allowed: Sequence[str], what: str, where: str) -> None:
    for key, item in entry.items():
        if key not in allowed:
            raise LaunchFileError(
                f'{where}:{item.line}: key {key!r} of {what} is outside the subset this '
                f'tooling reads (allowed: {", ".join(allowed)})')


def _string(item: _Item | None, key: str, what: str, where: str,
            required: bool = True) -> str | None:
    if item is None:
        if required:
            raise LaunchFileError(f'{where}: {what} has no {key!r}')
        return None
    if not isinstance(item.value, str):
        raise LaunchFileError(f'{where}:{item.line}: {key!r} of {what} must be a string (quote '
                              f'it, as launch_yaml requires), got {item.value!r}')
    return item.value


def read(path: str) -> LaunchDescription:
    """Read and check the structure of a launch file (no substitution yet).

    :raises LaunchFileError: a key or entity outside the subset (named, with its line), or a
        file that is not a launch file.
    :raises FileNotFoundError: no such file.
    """
    with open(path, encoding='utf-8') as handle:
        text = handle.read()
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        raise LaunchFileError(f'{path}: not YAML: {err}') from None
    if root is None:
        raise LaunchFileError(f'{path}: empty file')
    doc = _wrap(root, path)
    if not isinstance(doc.value, dict) or list(doc.value) != ['launch']:
        raise LaunchFileError(f'{path}:{doc.line}: the document must be one key, launch:, '
                              'holding a list of entities')
    entities = doc.value['launch']
    if not isinstance(entities.value, list):
        raise LaunchFileError(f'{path}:{entities.line}: launch: must hold a list of entities')
    desc = LaunchDescription(path)
    for item in entities.value:
        if not isinstance(item.value, dict) or len(item.value) != 1:
            raise LaunchFileError(f'{path}:{item.line}: each entity is a mapping with one key, '
                                  'its kind (arg or node)')
        (kind, body), = item.value.items()
        where = f'{path}:{body.line}'
        if kind not in ('arg', 'node'):
            raise LaunchFileError(f'{where}: entity {kind!r} is outside the subset this '
                                  'tooling reads (arg, node)')
        if not isinstance(body.value, dict):
            raise LaunchFileError(f'{where}: {kind} must be a mapping of attributes')
        if kind == 'arg':
            _check_keys(body.value, ARG_KEYS, 'arg', path)
            name = _string(body.value.get('name'), 'name', 'arg', where)
            desc.arguments.append(LaunchArgument(
                name, _string(body.value.get('default'), 'default', f'arg {name!r}', path,
                              required=False),
                _string(body.value.get('description'), 'description', f'arg {name!r}', path,
                        required=False) or '', body.line,
                _choices(body.value.get('choice'), name, path)))
        else:
            label = _node_label(body.value)
            _check_keys(body.value, NODE_KEYS, f'node {label}', path)
            for key in ('param', 'remap'):
                lst = body.value.get(key)
                if lst is None:
                    continue
                if not isinstance(lst.value, list):
                    raise LaunchFileError(f'{path}:{lst.line}: {key!r} of node {label} must be '
                                          'a list')
                allowed = PARAM_KEYS if key == 'param' else REMAP_KEYS
                for entry in lst.value:
                    if not isinstance(entry.value, dict):
                        raise LaunchFileError(f'{path}:{entry.line}: each {key} of node '
                                              f'{label} is a mapping')
                    _check_keys(entry.value, allowed, f'a {key} of node {label}', path)
            desc.nodes.append((body.line, body.value))
    names = [a.name for a in desc.arguments]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise LaunchFileError(f'{path}: launch argument(s) declared twice: {dup}')
    return desc


def _choices(item: _Item | None, name: str, path: str) -> tuple[str, ...]:
    if item is None:
        return ()
    if not isinstance(item.value, list) or not item.value:
        raise LaunchFileError(f'{path}:{item.line}: choice of arg {name!r} must be a list of '
                              'value: entries')
    out = []
    for entry in item.value:
        if not isinstance(entry.value, dict):
            raise LaunchFileError(f'{path}:{entry.line}: each choice of arg {name!r} is a '
                                  'mapping with value:')
        _check_keys(entry.value, ('value',), f'a choice of arg {name!r}', path)
        out.append(_string(entry.value.get('value'), 'value', f'a choice of arg {name!r}',
                           path))
    return tuple(out)


def _node_label(body: dict) -> str:
    for key in ('name', 'exec'):
        item = body.get(key)
        if item is not None and isinstance(item.value, str):
            return repr(item.value)
    return '(unnamed)'


# ------------------------------------------------------------------ evaluating

def argument_values(desc: LaunchDescription, given: Mapping[str, str],
                    find_share: Callable[[str], str] = _find_share) -> dict[str, str]:
    """Each declared argument's value: given, else its default (substituted in order).

    :raises LaunchFileError: an argument given that the file does not declare (a typo would
        otherwise be ignored silently), or a required one (no default) not given.
    """
    unknown = sorted(set(given) - {a.name for a in desc.arguments})
    if unknown:
        raise LaunchFileError(f'{desc.path}: unknown launch argument(s) {unknown}; declared: '
                              f'{", ".join(a.name for a in desc.arguments)}')
    values: dict[str, str] = {}
    sub = _Substituter(values, find_share)
    for arg in desc.arguments:
        if arg.name in given:
            values[arg.name] = str(given[arg.name])
        elif arg.default is not None:
            values[arg.name] = sub.expand(arg.default, f'{desc.path}:{arg.line}: arg '
                                          f'{arg.name!r}')
        else:
            raise LaunchFileError(f'{desc.path}:{arg.line}: launch argument {arg.name!r} has '
                                  'no default and was not given')
        if arg.choices and values[arg.name] not in arg.choices:
            raise LaunchFileError(f'{desc.path}:{arg.line}: launch argument {arg.name!r}: '
                                  f'{values[arg.name]!r} is not one of {list(arg.choices)}')
    return values


def evaluate(desc: LaunchDescription, given: Mapping[str, str] | None = None,
             find_share: Callable[[str], str] = _find_share) -> list[LaunchNode]:
    """The nodes the file starts for these launch arguments, in file order.

    :param given: launch argument values (as ``NAME:=VALUE`` on ``ros2 launch``).
    :param find_share: package -> share directory (default: the ament index).
    :raises LaunchFileError: a substitution outside the subset, an unknown argument, a bad
        condition, name, namespace or value (each message names the node and the line).
    """
    values = argument_values(desc, given or {}, find_share)
    sub = _Substituter(values, find_share)
    nodes = []
    for line, body in desc.nodes:
        node = _evaluate_node(desc.path, line, body, sub)
        if node is not None:
            nodes.append(node)
    return nodes


def _evaluate_node(path: str, line: int, body: dict, sub: _Substituter) -> LaunchNode | None:
    """One node entry for the arguments in ``sub``; None when its condition does not hold."""
    label = _node_label(body)
    where = f'{path}:{line}: node {label}'

    def text(key: str, required: bool = False) -> str | None:
        raw = _string(body.get(key), key, f'node {label}', path, required)
        return None if raw is None else sub.expand(raw, f'{where}, {key!r}')

    if 'if' in body and 'unless' in body:
        raise LaunchFileError(f'{where}: if and unless cannot both be given')
    if 'if' in body and not condition(text('if'), f'{where}, if'):
        return None
    if 'unless' in body and condition(text('unless'), f'{where}, unless'):
        return None
    name = text('name')
    try:
        if name is not None:
            validate_node_name(name)
        namespace = normalize_namespace(text('namespace'))
    except LaunchFileError as err:
        raise LaunchFileError(f'{where}: {err}') from None
    params = [_evaluate_param(path, label, item, sub)
              for item in (body['param'].value if 'param' in body else [])]
    remaps = []
    for entry_item in (body['remap'].value if 'remap' in body else []):
        entry = entry_item.value
        rwhere = f'{path}:{entry_item.line}: node {label}, remap'
        what = f'a remap of node {label}'
        src = sub.expand(_string(entry.get('from'), 'from', what, path), rwhere)
        dst = sub.expand(_string(entry.get('to'), 'to', what, path), rwhere)
        remaps.append((src, dst))
    return LaunchNode(text('pkg', required=True), text('exec', required=True), name, namespace,
                      tuple(params), tuple(remaps), line)


def _evaluate_param(path: str, label: str, entry_item: _Item, sub: _Substituter) -> tuple:
    """('file', path) or ('param', name, value) of one ``param`` entry."""
    entry = entry_item.value
    pwhere = f'{path}:{entry_item.line}: node {label}, param'
    what = f'a param of node {label}'
    if 'from' in entry:
        if set(entry) - {'from'}:
            raise LaunchFileError(f'{pwhere}: from: takes no other key '
                                  f'({sorted(set(entry) - {"from"})})')
        file = sub.expand(_string(entry['from'], 'from', what, path), pwhere)
        if not os.path.isfile(file):
            raise LaunchFileError(f'{pwhere}: parameter file {file} does not exist')
        return ('file', os.path.abspath(file))
    pname = sub.expand(_string(entry.get('name'), 'name', what, path), pwhere)
    pwhere = f'{pwhere} {pname!r}'
    if 'value' not in entry:
        raise LaunchFileError(f'{pwhere}: needs a value (nested parameters are outside the '
                              'subset)')
    type_name = _string(entry.get('type'), 'type', f'param {pname!r}', path, required=False)
    if type_name is not None and type_name not in PARAM_TYPES:
        raise LaunchFileError(f'{pwhere}: type {type_name!r} is outside the subset '
                              f'({", ".join(PARAM_TYPES)})')
    raw = entry['value'].value
    if isinstance(raw, str):
        value = convert(sub.expand(raw, pwhere), type_name, pwhere)
    elif isinstance(raw, (bool, int, float)):
        value = raw if type_name is None else convert(format_value(raw), type_name, pwhere)
    else:
        raise LaunchFileError(f'{pwhere}: value {raw!r} is not a scalar')
    return ('param', pname, value)


def load(path: str, given: Mapping[str, str] | None = None,
         find_share: Callable[[str], str] = _find_share) -> list[LaunchNode]:
    """:func:`read` + :func:`evaluate`."""
    return evaluate(read(path), given, find_share)


def package_launch_file(package: str, name: str) -> str:
    """Where ``ros2 launch PACKAGE NAME`` finds the file: ``<share>/launch/NAME``.

    Outside an installed workspace, the source tree's ``src/<package>/launch/NAME``.
    """
    try:
        path = os.path.join(_find_share(package), 'launch', name)
    except (LaunchFileError, ImportError):
        path = ''
    if path and os.path.isfile(path):
        return path
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(__file__))), 'launch',
                       name)
    if os.path.isfile(src):
        return src
    raise FileNotFoundError(f'launch file {name} of {package} not found (installed: '
                            f'{path or "package not on AMENT_PREFIX_PATH"}; source: {src})')
