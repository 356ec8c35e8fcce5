"""Message definitions as rosbag2 stores them: .msg texts with dependencies, type hashes, stamps.

The schema of a type is its ``.msg`` text followed by every dependency, each introduced by a
line of 80 ``=`` and a line ``MSG: pkg/Type`` (depth first, each type once); the type hash is
the RIHS01 hash rosidl writes into ``share/<pkg>/msg/<Type>.json``. Pure Python (no rclpy).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import json
import os
import re
import struct
import sys

from ament_index_python.packages import get_package_share_directory

SCHEMA_ENCODING = 'ros2msg'
DEFINITION_SEPARATOR = '=' * 80

_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))

_TYPE_NAME_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv)/)?([A-Za-z][A-Za-z0-9_]*)$')


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, namespace, type).

    :param type_name: a ROS 2 interface name.
    :return: (package, 'msg' or 'srv', type).
    :raises ValueError: if the name is not of that form.
    """
    match = _TYPE_NAME_RE.match(type_name)
    if not match:
        raise ValueError(f'not a ROS 2 message type name: {type_name!r}')
    return match.group(1), match.group(2) or 'msg', match.group(3)


def full_type_name(type_name: str) -> str:
    """Return the ``pkg/msg/Type`` form of a type name.

    :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
    :return: ``pkg/msg/Type``.
    """
    package, namespace, name = split_type_name(type_name)
    return f'{package}/{namespace}/{name}'


def _search_prefixes(extra_prefixes: Sequence[str] | None = None) -> list[str]:
    prefixes: list[str] = list(extra_prefixes or ())
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry and entry not in prefixes:
            prefixes.append(entry)
    # The PyPI wheels install share/<pkg> under the interpreter prefix, without setting
    # AMENT_PREFIX_PATH: search there too.
    for entry in (sys.prefix, sys.base_prefix):
        if entry not in prefixes:
            prefixes.append(entry)
    return prefixes


def find_interface_file(type_name: str, extension: str,
                        extra_prefixes: Sequence[str] | None = None) -> str | None:
    """Find ``share/<pkg>/<msg|srv>/<Type><extension>`` of an interface type.

    The ament index (``ament_index_python.get_package_share_directory``) is asked first when
    AMENT_PREFIX_PATH is set; then each prefix in ``extra_prefixes``, AMENT_PREFIX_PATH and
    the Python prefix is searched directly.

    :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
    :param extension: '.msg', '.json' or '.idl'.
    :param extra_prefixes: install prefixes to search first.
    :return: the path, or None if not found.
    """
    package, namespace, name = split_type_name(type_name)
    candidates: list[str] = []
    for prefix in _search_prefixes(extra_prefixes):
        candidates.append(os.path.join(prefix, 'share', package))
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            candidates.insert(0, get_package_share_directory(package))
        except (LookupError, OSError, ValueError):
            pass
    for share in candidates:
        path = os.path.join(share, namespace, name + extension)
        if os.path.isfile(path):
            return path
    return None


def _strip_comment(line: str) -> str:
    return line.split('#', 1)[0].strip()


def _field_lines(text: str) -> Iterator[tuple[str, str]]:
    """Yield (type token, rest) of each field or constant line of a .msg text."""
    for raw in text.splitlines():
        line = _strip_comment(raw)
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        yield parts[0], parts[1]


def _base_type(token: str) -> str:
    base = token.split('[', 1)[0]
    return base.split('<=', 1)[0]


def msg_dependencies(text: str, package: str) -> list[str]:
    """Return the message types a .msg text refers to, sorted, as rosbag2 spells them.

    Field types ``pkg/Type`` stay as written, ``Type`` becomes ``<package>/Type``, and a bare
    ``Header`` becomes ``std_msgs/Header``.

    :param text: the .msg file text.
    :param package: the package the text belongs to.
    :return: sorted unique dependency names.
    """
    deps = set()
    for token, _ in _field_lines(text):
        base = _base_type(token)
        if base in _PRIMITIVE_TYPES:
            continue
        if '/' in base:
            deps.add(base)
        elif base == 'Header':
            deps.add('std_msgs/Header')
        else:
            deps.add(f'{package}/{base}')
    return sorted(deps)


class MessageDefinitionCache:
    """Loads .msg texts and builds rosbag2's full definition text, type hashes, stamp layout.

    :param extra_prefixes: install prefixes searched before AMENT_PREFIX_PATH and sys.prefix.
    """

    def __init__(self, extra_prefixes: Sequence[str] | None = None) -> None:
        self._extra_prefixes = list(extra_prefixes or ())
        self._texts: dict[str, str] = {}
        self._full: dict[str, str] = {}
        self._hashes: dict[str, str] = {}
        self._stamp_layout: dict[str, bool] = {}

    def msg_text(self, type_name: str) -> str:
        """Return the .msg text of a type.

        :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
        :return: the file text.
        :raises LookupError: if no .msg file is found.
        """
        key = full_type_name(type_name)
        if key not in self._texts:
            path = find_interface_file(key, '.msg', self._extra_prefixes)
            if path is None:
                raise LookupError(
                    f'no .msg definition found for {type_name} (searched share/<pkg>/msg '
                    f'under {_search_prefixes(self._extra_prefixes)})')
            with open(path, encoding='utf-8') as f:
                self._texts[key] = f.read()
        return self._texts[key]

    def full_text(self, type_name: str) -> str:
        """Return the schema text rosbag2 writes: the definition and all its dependencies.

        :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
        :return: the concatenated definition text.
        """
        key = full_type_name(type_name)
        if key in self._full:
            return self._full[key]
        seen = set()

        def append(name: str, depth: int) -> str:
            if depth <= 0:
                raise RecursionError(f'message definition of {type_name} nests too deep')
            package = split_type_name(name)[0]
            text = self.msg_text(name)
            result = text
            for dep in msg_dependencies(text, package):
                if dep in seen:
                    continue
                seen.add(dep)
                result += '\n' + DEFINITION_SEPARATOR + '\n' + 'MSG: ' + dep + '\n'
                result += append(dep, depth - 1)
            return result

        self._full[key] = append(key, 50)
        return self._full[key]

    def type_hash(self, type_name: str) -> str:
        """Return the RIHS01 type description hash of a type ('' if unknown).

        Read from the ``share/<pkg>/msg/<Type>.json`` type description that rosidl generates.

        :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
        :return: 'RIHS01_<hex>' or ''.
        """
        key = full_type_name(type_name)
        if key not in self._hashes:
            value = ''
            path = find_interface_file(key, '.json', self._extra_prefixes)
            if path is not None:
                try:
                    with open(path, encoding='utf-8') as f:
                        data = json.load(f)
                    for entry in data.get('type_hashes', []):
                        if entry.get('type_name') == key:
                            value = str(entry.get('hash_string', ''))
                            break
                except (OSError, ValueError):
                    value = ''
            self._hashes[key] = value
        return self._hashes[key]

    def starts_with_stamp(self, type_name: str) -> bool:
        """Tell whether the first field of a type is a std_msgs/Header or a Time.

        Such messages carry their source time in the first 8 CDR bytes after the
        encapsulation header (int32 sec, uint32 nanosec).

        :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
        :return: True if the stamp can be read by :func:`stamp_from_cdr`.
        """
        key = full_type_name(type_name)
        if key not in self._stamp_layout:
            result = False
            try:
                text = self.msg_text(key)
            except LookupError:
                text = ''
            for token, rest in _field_lines(text):
                if '=' in rest.split(None, 1)[0]:
                    continue  # a constant, not a field
                result = token in ('std_msgs/Header', 'Header', 'builtin_interfaces/Time')
                break
            self._stamp_layout[key] = result
        return self._stamp_layout[key]


def header_stamp_ns(data: bytes) -> int:
    """Read a leading builtin_interfaces/Time (header.stamp) from serialized CDR bytes.

    :param data: the serialized message, starting with the 4-byte encapsulation header.
    :return: the stamp in nanoseconds (0 is a valid stamp: the first sample of a sim-time run).
    :raises ValueError: if the data is too short to hold a stamp.
    """
    if len(data) < 12:
        raise ValueError('serialized message too short for a header stamp')
    little = data[1] & 0x01 == 1
    sec, nanosec = struct.unpack('<iI' if little else '>iI', data[4:12])
    return sec * 1_000_000_000 + nanosec


def stamp_from_cdr(data: bytes) -> int | None:
    """The header stamp as a bag's publish time: :func:`header_stamp_ns`, with 0 as "no stamp".

    :param data: the serialized message, starting with the 4-byte encapsulation header.
    :return: the stamp in nanoseconds, or None if the data is too short or the stamp is 0.
    """
    if len(data) < 12:
        return None
    stamp_ns = header_stamp_ns(data)
    return stamp_ns if stamp_ns > 0 else None
