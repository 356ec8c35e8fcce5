"""rosbag2-compatible MCAP bags: writer, reader and recovery of killed recordings.

Pure Python (mcap, zstandard/lz4, pyyaml; no rclpy). A bag is a directory laid out as
``ros2 bag record -s mcap`` (Jazzy) lays it out::

    rosbag2_YYYY_MM_DD-HH_MM_SS/
        metadata.yaml                          rosbag2_bagfile_information, version 9
        rosbag2_YYYY_MM_DD-HH_MM_SS_0.mcap     profile 'ros2'

The MCAP file follows what the rosbag2 MCAP storage plugin writes (learned from the
``rosbag2_storage_mcap`` sources and the MCAP ``ros2`` profile):

- one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, holding the
  ``.msg`` text followed by every dependency, each introduced by a line of 80 ``=`` and a
  line ``MSG: pkg/Type`` (dependencies in sorted order, depth first, each type once);
- one channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the
  YAML list of the publishers' QoS, version-9 spelling) and ``topic_type_hash`` (RIHS01);
- chunked and compressed (zstd by default; lz4 or none on request), with message indexes,
  chunk indexes, statistics and summary offsets;
- a metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag metadata
  (as in metadata.yaml, without the top key) plus ``ROS_DISTRO``.

Differences from rosbag2, on purpose: rosbag2's MCAP default is uncompressed chunks; here
chunks are zstd-compressed (as rosbag2's ``zstd_fast`` preset would give). Chunks are also
closed every ``flush_interval_s`` so that a recorder killed with SIGKILL loses at most that
much data; :func:`recover` rewrites such a file whole.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Iterator, Sequence
import dataclasses
import datetime
import io
import json
import os
import re
import struct
import sys
import threading
import time
from typing import Any, Self

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
import yaml

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
METADATA_FILENAME = 'metadata.yaml'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
PROFILE = 'ros2'
LIBRARY = 'fourwia_bringup.bag'
DEFINITION_SEPARATOR = '=' * 80
DEFAULT_CHUNK_SIZE = 768 * 1024  # bytes: the MCAP C++ writer's default, used by rosbag2
DEFAULT_FLUSH_INTERVAL_S = 1.0
MCAP_MAGIC = b'\x89MCAP0\r\n'

# rmw's spelling of an infinite duration (RMW_DURATION_INFINITE = INT64_MAX ns) in rosbag2 YAML.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))

_TYPE_NAME_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv)/)?([A-Za-z][A-Za-z0-9_]*)$')


# --------------------------------------------------------------------------------------------
# QoS profiles in rosbag2's YAML
# --------------------------------------------------------------------------------------------

# Enum values of rmw (and rclpy) -> rosbag2 version-9 strings (rmw_qos_*_policy_to_str).
_HISTORY_NAMES = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY_NAMES = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                      4: 'best_available'}
_DURABILITY_NAMES = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                     4: 'best_available'}
_LIVELINESS_NAMES = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                     5: 'best_available'}
_POLICY_NAMES = {
    'history': _HISTORY_NAMES,
    'reliability': _RELIABILITY_NAMES,
    'durability': _DURABILITY_NAMES,
    'liveliness': _LIVELINESS_NAMES,
}


def default_qos_profile() -> dict[str, Any]:
    """Return rosbag2's default profile (rclcpp default: keep_last 10, reliable, volatile).

    :return: a QoS profile dict in rosbag2's version-9 spelling.
    """
    return {
        'history': 'keep_last',
        'depth': 10,
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': dict(INFINITE_DURATION),
        'lifespan': dict(INFINITE_DURATION),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(INFINITE_DURATION),
        'avoid_ros_namespace_conventions': False,
    }


def normalize_qos_profile(profile: dict[str, Any]) -> dict[str, Any]:
    """Return a profile in version-9 spelling (policy names as strings, all keys present).

    Accepts the integer enums of metadata versions <= 8 as well as the names of version 9.

    :param profile: a QoS mapping as read from a bag or built by a recorder.
    :return: a new dict with every rosbag2 key, in rosbag2's key order.
    :raises ValueError: if a policy value is not known.
    """
    out = default_qos_profile()
    for key in out:
        if key not in profile:
            continue
        value = profile[key]
        if key in _POLICY_NAMES:
            names = _POLICY_NAMES[key]
            if isinstance(value, bool) or not isinstance(value, (int, str)):
                raise ValueError(f'QoS {key}: unexpected value {value!r}')
            if isinstance(value, int):
                if value not in names:
                    raise ValueError(f'QoS {key}: unknown enum value {value}')
                value = names[value]
            elif value not in names.values():
                raise ValueError(f'QoS {key}: unknown policy {value!r}')
        elif key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            value = {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
        elif key == 'depth':
            value = int(value)
        else:
            value = bool(value)
        out[key] = value
    return out


def serialize_qos_profiles(profiles: Sequence[dict[str, Any]]) -> str:
    """Serialize QoS profiles as rosbag2 stores them in MCAP channel metadata.

    :param profiles: QoS profile dicts (any spelling accepted by normalize_qos_profile).
    :return: the YAML text of the list (block style, no trailing newline); '[]' if empty,
        as yaml-cpp dumps an empty sequence.
    """
    if not profiles:
        return '[]'
    data = [normalize_qos_profile(p) for p in profiles]
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False).rstrip('\n')


def parse_qos_profiles(text: str) -> list[dict[str, Any]]:
    """Parse the offered_qos_profiles YAML of a channel (any metadata version).

    :param text: the YAML text ('' gives an empty list).
    :return: normalized profile dicts.
    """
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError('offered_qos_profiles is not a YAML list')  # noqa: TRY004
    return [normalize_qos_profile(p) for p in data]


def adapt_offer_to_recorded_offers(profiles: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Choose the profile a player offers for a topic, as ``ros2 bag play`` does.

    If every recorded publisher offered the same compatibility-relevant policies
    (reliability, durability, deadline, liveliness, lease duration), that profile with the
    default history (keep_last 10) is offered; otherwise rosbag2's default profile.

    :param profiles: recorded offered profiles of the topic.
    :return: the profile to offer, version-9 spelling.
    """
    if not profiles:
        return default_qos_profile()
    norm = [normalize_qos_profile(p) for p in profiles]
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    first = norm[0]
    if all(all(p[k] == first[k] for k in keys) for p in norm[1:]):
        chosen = dict(first)
        chosen['history'] = 'keep_last'
        chosen['depth'] = 10
        return chosen
    return default_qos_profile()


# --------------------------------------------------------------------------------------------
# Message definitions, type hashes and header stamps
# --------------------------------------------------------------------------------------------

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
            from ament_index_python.packages import get_package_share_directory
            candidates.insert(0, get_package_share_directory(package))
        except (ImportError, LookupError, OSError, ValueError):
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


def stamp_from_cdr(data: bytes) -> int | None:
    """Read a leading builtin_interfaces/Time (header.stamp) from serialized CDR bytes.

    :param data: the serialized message, starting with the 4-byte encapsulation header.
    :return: the stamp in nanoseconds, or None if the data is too short or the stamp is 0.
    """
    if len(data) < 12:
        return None
    little = data[1] & 0x01 == 1
    sec, nanosec = struct.unpack('<iI' if little else '>iI', data[4:12])
    stamp_ns = sec * 1_000_000_000 + nanosec
    return stamp_ns if stamp_ns > 0 else None


# --------------------------------------------------------------------------------------------
# metadata.yaml
# --------------------------------------------------------------------------------------------

class _MetadataDumper(yaml.SafeDumper):
    """A dumper that indents lists under their key and writes None as '~' (yaml-cpp style)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> Any:
        return super().increase_indent(flow, False)


_MetadataDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def dump_metadata_yaml(info: dict[str, Any]) -> str:
    """Render bag information as metadata.yaml text.

    :param info: the rosbag2_bagfile_information mapping.
    :return: YAML text with the top key ``rosbag2_bagfile_information``.
    """
    return yaml.dump({'rosbag2_bagfile_information': info}, Dumper=_MetadataDumper,
                     default_flow_style=False, sort_keys=False, width=1 << 16)


def read_metadata_yaml(bag_dir: str) -> dict[str, Any]:
    """Read ``<bag_dir>/metadata.yaml``.

    :param bag_dir: the bag directory.
    :return: the rosbag2_bagfile_information mapping.
    :raises FileNotFoundError: if there is none.
    :raises ValueError: if it is not rosbag2 bag information.
    """
    path = os.path.join(bag_dir, METADATA_FILENAME)
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    if not isinstance(data, dict) or 'rosbag2_bagfile_information' not in data:
        raise ValueError(f'{path} is not a rosbag2 metadata file')
    return data['rosbag2_bagfile_information']


@dataclasses.dataclass
class TopicInfo:
    """One topic of a bag.

    :param name: topic name.
    :param type: message type, ``pkg/msg/Type``.
    :param offered_qos_profiles: the recorded publishers' QoS (version-9 dicts).
    :param type_description_hash: RIHS01 hash ('' if unknown).
    :param message_count: messages recorded on the topic.
    :param serialization_format: 'cdr'.
    """

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0
    serialization_format: str = SERIALIZATION_FORMAT


def build_bag_info(topics: Sequence[TopicInfo], relative_file: str, start_ns: int,
                   end_ns: int, message_count: int,
                   custom_data: dict[str, str] | None = None,
                   ros_distro: str = ROS_DISTRO) -> dict[str, Any]:
    """Build the rosbag2_bagfile_information mapping of a single-file MCAP bag.

    :param topics: the topics, with message counts.
    :param relative_file: the .mcap file name relative to the bag directory.
    :param start_ns: earliest log time (0 if no message).
    :param end_ns: latest log time.
    :param message_count: total number of messages.
    :param custom_data: free key/value strings (None -> '~').
    :param ros_distro: ROS distribution name.
    :return: the mapping, keys in rosbag2's order.
    """
    duration_ns = max(0, end_ns - start_ns) if message_count else 0
    topic_entries = []
    for topic in topics:
        topic_entries.append({
            'topic_metadata': {
                'name': topic.name,
                'type': topic.type,
                'serialization_format': topic.serialization_format,
                'offered_qos_profiles': [normalize_qos_profile(p)
                                         for p in topic.offered_qos_profiles],
                'type_description_hash': topic.type_description_hash,
            },
            'message_count': int(topic.message_count),
        })
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': int(duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
        'message_count': int(message_count),
        'topics_with_message_count': topic_entries,
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{
            'path': relative_file,
            'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
            'duration': {'nanoseconds': int(duration_ns)},
            'message_count': int(message_count),
        }],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def topics_from_info(info: dict[str, Any]) -> list[TopicInfo]:
    """Return the topics listed in a rosbag2_bagfile_information mapping.

    :param info: the mapping (any version >= 4).
    :return: TopicInfo per topic, in file order.
    """
    out = []
    for entry in info.get('topics_with_message_count') or []:
        meta = entry['topic_metadata']
        profiles = meta.get('offered_qos_profiles') or []
        if isinstance(profiles, str):
            profiles = parse_qos_profiles(profiles)
        else:
            profiles = [normalize_qos_profile(p) for p in profiles]
        out.append(TopicInfo(
            name=meta['name'], type=meta['type'], offered_qos_profiles=profiles,
            type_description_hash=meta.get('type_description_hash', '') or '',
            message_count=int(entry.get('message_count', 0)),
            serialization_format=meta.get('serialization_format', SERIALIZATION_FORMAT)))
    return out


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """Return rosbag2's default bag directory name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``.

    :param now: the local time to use (default: now).
    :return: the name.
    """
    now = now or datetime.datetime.now()
    return now.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}


class BagWriter:
    """Write a rosbag2 MCAP bag directory.

    Use as a context manager or call :meth:`close`. Topics are added with :meth:`add_topic`
    (schema and channel records are written then) and messages with :meth:`write`.

    :param bag_dir: directory to create; None gives rosbag2's default name in parent_dir.
    :param parent_dir: where a default-named bag is created.
    :param compression: chunk compression, 'zstd', 'lz4' or 'none'.
    :param chunk_size: chunk size in bytes (uncompressed) before a chunk is closed.
    :param flush_interval_s: close the open chunk and flush the file when this much wall time
        has passed since the last flush (bounds the loss if the process is killed); 0 or
        None disables it.
    :param custom_data: key/value strings for metadata custom_data.
    :param definition_prefixes: extra install prefixes to look for .msg files in.
    :raises FileExistsError: if the bag directory exists already (as rosbag2 refuses).
    :raises ValueError: on an unknown compression or a non-positive chunk size.
    """

    def __init__(self, bag_dir: str | None = None, *, parent_dir: str = '.',
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float | None = DEFAULT_FLUSH_INTERVAL_S,
                 custom_data: dict[str, str] | None = None,
                 definition_prefixes: Sequence[str] | None = None) -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(f'compression must be one of {sorted(_COMPRESSIONS)}, '
                             f'got {compression!r}')
        if int(chunk_size) <= 0:
            raise ValueError(f'chunk_size must be positive, got {chunk_size}')
        if bag_dir is None:
            bag_dir = os.path.join(parent_dir, default_bag_name())
        bag_dir = os.path.normpath(bag_dir)
        if os.path.exists(bag_dir):
            raise FileExistsError(
                f"Output folder '{bag_dir}' already exists: refusing to overwrite a bag "
                '(choose another --output or remove it).')
        os.makedirs(bag_dir)
        self.path = bag_dir
        self.relative_file = os.path.basename(bag_dir) + '_0.mcap'
        self.mcap_path = os.path.join(bag_dir, self.relative_file)
        self._stream = open(self.mcap_path, 'xb')  # noqa: SIM115 - open until close()
        self._writer = Writer(self._stream, chunk_size=int(chunk_size),
                              compression=_COMPRESSIONS[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._definitions = MessageDefinitionCache(definition_prefixes)
        self._custom_data = dict(custom_data or {})
        self._lock = threading.Lock()
        self._topics: dict[str, TopicInfo] = {}
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._stamp_topics: dict[str, bool] = {}
        self._sequence: dict[str, int] = {}
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._flush_interval_s = float(flush_interval_s or 0.0)
        self._last_flush = time.monotonic()
        self._closed = False
        self.info: dict[str, Any] | None = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        with self._lock:
            return {name: t.message_count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._message_count

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics added so far (name -> TopicInfo; a copy)."""
        with self._lock:
            return {k: dataclasses.replace(v) for k, v in self._topics.items()}

    def has_topic(self, name: str) -> bool:
        """Tell whether a topic was added.

        :param name: topic name.
        :return: True if added.
        """
        return name in self._topics

    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[dict[str, Any]] = (),
                  type_description_hash: str | None = None,
                  message_definition: str | None = None) -> None:
        """Add a topic: its schema (once per type) and channel.

        :param name: topic name, e.g. '/wheel_speeds'.
        :param type_name: ``pkg/msg/Type`` (``pkg/Type`` accepted).
        :param offered_qos_profiles: the publishers' QoS profiles (dicts).
        :param type_description_hash: RIHS01 hash; None looks it up in the type's .json.
        :param message_definition: full schema text; None builds it from the .msg files.
        :raises ValueError: if the topic exists with another type, or the writer is closed.
        :raises LookupError: if no definition is given and none is found.
        """
        type_name = full_type_name(type_name)
        with self._lock:
            if self._closed:
                raise ValueError('bag writer is closed')
            if name in self._topics:
                if self._topics[name].type != type_name:
                    raise ValueError(f'topic {name} already added with type '
                                     f'{self._topics[name].type}, not {type_name}')
                return
            if message_definition is None:
                message_definition = self._definitions.full_text(type_name)
            if type_description_hash is None:
                type_description_hash = self._definitions.type_hash(type_name)
            profiles = [normalize_qos_profile(p) for p in offered_qos_profiles]
            schema_id = self._schema_ids.get(type_name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=type_name, encoding=SCHEMA_ENCODING,
                    data=message_definition.encode('utf-8'))
                self._schema_ids[type_name] = schema_id
            channel_id = self._writer.register_channel(
                topic=name, message_encoding=SERIALIZATION_FORMAT, schema_id=schema_id,
                metadata={
                    'offered_qos_profiles': serialize_qos_profiles(profiles),
                    'topic_type_hash': type_description_hash,
                })
            self._channel_ids[name] = channel_id
            self._topics[name] = TopicInfo(
                name=name, type=type_name, offered_qos_profiles=profiles,
                type_description_hash=type_description_hash)
            self._stamp_topics[name] = self._definitions.starts_with_stamp(type_name)
            self._sequence[name] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None,
              source_time_ns: int | None = None) -> None:
        """Write one serialized message.

        :param topic: an added topic.
        :param data: CDR bytes as received with ``raw=True``.
        :param log_time_ns: receive time (ns since epoch, or sim time).
        :param publish_time_ns: publish time to store; None takes the header stamp if the type
            starts with one, else source_time_ns, else log_time_ns.
        :param source_time_ns: the middleware's source timestamp, used when the message has
            no header stamp.
        :raises KeyError: if the topic was not added.
        :raises ValueError: if the writer is closed or a time is negative.
        """
        if log_time_ns < 0:
            raise ValueError(f'negative log time {log_time_ns}')
        with self._lock:
            if self._closed:
                raise ValueError('bag writer is closed')
            channel_id = self._channel_ids.get(topic)
            if channel_id is None:
                raise KeyError(f'topic {topic!r} was not added to the bag')
            if publish_time_ns is None:
                stamp = stamp_from_cdr(data) if self._stamp_topics[topic] else None
                if stamp is not None:
                    publish_time_ns = stamp
                elif source_time_ns is not None and source_time_ns >= 0:
                    publish_time_ns = source_time_ns
                else:
                    publish_time_ns = log_time_ns
            if publish_time_ns < 0:
                raise ValueError(f'negative publish time {publish_time_ns}')
            sequence = self._sequence[topic]
            self._sequence[topic] = sequence + 1
            self._writer.add_message(channel_id=channel_id, log_time=int(log_time_ns),
                                     data=bytes(data), publish_time=int(publish_time_ns),
                                     sequence=sequence & 0xFFFFFFFF)
            self._topics[topic].message_count += 1
            self._message_count += 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = int(log_time_ns)
            self._end_ns = max(self._end_ns, int(log_time_ns))
            if self._flush_interval_s > 0.0:
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval_s:
                    self._writer.flush()
                    self._last_flush = now

    def flush(self) -> None:
        """Close the open chunk and flush the file (data so far survives a kill)."""
        with self._lock:
            if not self._closed:
                self._writer.flush()
                self._last_flush = time.monotonic()

    def _bag_info(self) -> dict[str, Any]:
        return build_bag_info(
            list(self._topics.values()), self.relative_file, self._start_ns or 0,
            self._end_ns, self._message_count, self._custom_data or None)

    def close(self) -> dict[str, Any]:
        """Finish the MCAP file (rosbag2 metadata record, summary, index) and metadata.yaml.

        :return: the rosbag2_bagfile_information written (also kept in ``self.info``).
        """
        with self._lock:
            if self._closed:
                assert self.info is not None
                return self.info
            self._closed = True
            info = self._bag_info()
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': yaml.dump(info, Dumper=_MetadataDumper,
                                                 default_flow_style=False, sort_keys=False,
                                                 width=1 << 16),
                'ROS_DISTRO': ROS_DISTRO,
            })
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            _write_text_atomic(os.path.join(self.path, METADATA_FILENAME),
                               dump_metadata_yaml(info))
            self.info = info
            return info


def _write_text_atomic(path: str, text: str) -> None:
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class BagMessage:
    """One recorded message.

    :param topic: topic name.
    :param type_name: ``pkg/msg/Type``.
    :param data: serialized CDR bytes.
    :param log_time_ns: receive time.
    :param publish_time_ns: source (header stamp) time.
    :param sequence: per-topic write counter.
    """

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int = 0


def bag_files(bag: str) -> list[str]:
    """Return the .mcap files of a bag directory (or the file itself).

    Uses metadata.yaml's relative_file_paths when present, else every ``*.mcap`` sorted.

    :param bag: a bag directory or a .mcap file.
    :return: absolute-or-relative paths of the files.
    :raises FileNotFoundError: if there are none.
    """
    if os.path.isfile(bag):
        return [bag]
    paths: list[str] = []
    try:
        info = read_metadata_yaml(bag)
        paths = [os.path.join(bag, p) for p in info.get('relative_file_paths') or []]
    except (FileNotFoundError, ValueError):
        paths = []
    paths = [p for p in paths if os.path.isfile(p)]
    if not paths:
        paths = sorted(os.path.join(bag, n) for n in os.listdir(bag) if n.endswith('.mcap'))
    if not paths:
        raise FileNotFoundError(f'no .mcap file in {bag}')
    return paths


def _read_summary(path: str) -> Any:
    """Return the MCAP summary of a file, or None if it has none (e.g. a killed writer)."""
    try:
        with open(path, 'rb') as f:
            return make_reader(f).get_summary()
    except (McapError, ValueError, struct.error):
        return None


class BagReader:
    """Read a bag written by :class:`BagWriter` (or by rosbag2 with the MCAP plugin).

    :param bag: a bag directory or a single .mcap file.
    """

    def __init__(self, bag: str) -> None:
        self.path = bag
        self.files = bag_files(bag)
        self.metadata: dict[str, Any] | None = None
        if os.path.isdir(bag):
            try:
                self.metadata = read_metadata_yaml(bag)
            except FileNotFoundError:
                self.metadata = None
        self._topics = self._read_topics()

    def _read_topics(self) -> dict[str, TopicInfo]:
        topics: dict[str, TopicInfo] = {}
        for path in self.files:
            summary = _read_summary(path)
            if summary is None:
                raise ValueError(f'{path} has no summary (recording not closed?): '
                                 'run recover() on the bag first')
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                info = topics.get(channel.topic)
                if info is None:
                    info = TopicInfo(
                        name=channel.topic, type=schema.name if schema else '',
                        offered_qos_profiles=parse_qos_profiles(
                            channel.metadata.get('offered_qos_profiles', '')),
                        type_description_hash=channel.metadata.get('topic_type_hash', ''),
                        serialization_format=channel.message_encoding)
                    topics[channel.topic] = info
                info.message_count += int(counts.get(channel_id, 0))
        return topics

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics of the bag, from the MCAP summary (name -> TopicInfo)."""
        return self._topics

    @property
    def message_count(self) -> int:
        """Total messages in the bag."""
        return sum(t.message_count for t in self._topics.values())

    def messages(self, topics: Iterable[str] | None = None,
                 start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Iterate messages in log-time order.

        :param topics: only these topics (None: all).
        :param start_ns: first log time included.
        :param end_ns: log times before this are included (exclusive bound).
        :return: an iterator of BagMessage.
        """
        wanted = None if topics is None else list(topics)
        for path in self.files:
            with open(path, 'rb') as f:
                reader = make_reader(f)
                for schema, channel, message in reader.iter_messages(
                        topics=wanted, starting_at=start_ns, ending_before=end_ns,
                        log_time_order=True):
                    yield BagMessage(
                        topic=channel.topic, type_name=schema.name if schema else '',
                        data=message.data, log_time_ns=message.log_time,
                        publish_time_ns=message.publish_time, sequence=message.sequence)

    def time_range_ns(self) -> tuple[int, int]:
        """Return (first, last) log time over all files.

        :return: nanoseconds; (0, 0) for an empty bag.
        """
        first, last, any_msg = 0, 0, False
        for path in self.files:
            summary = _read_summary(path)
            stats = summary.statistics if summary else None
            if stats is None or stats.message_count == 0:
                continue
            if not any_msg or stats.message_start_time < first:
                first = stats.message_start_time
            last = max(last, stats.message_end_time)
            any_msg = True
        return first, last


def bag_info_from_file(mcap_path: str, relative_file: str | None = None,
                       custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """Compute rosbag2_bagfile_information from a complete MCAP file's summary.

    :param mcap_path: path of the .mcap file.
    :param relative_file: name to list in the metadata (default: the file's base name).
    :param custom_data: custom_data to carry over.
    :return: the mapping.
    """
    reader = BagReader(mcap_path)
    first, last = reader.time_range_ns()
    return build_bag_info(list(reader.topics.values()),
                          relative_file or os.path.basename(mcap_path), first, last,
                          reader.message_count, custom_data)


# --------------------------------------------------------------------------------------------
# Recovery of a killed recording
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class RecoveryResult:
    """What :func:`recover` did.

    :param mcap_path: the rewritten file.
    :param was_complete: the file had its footer already (only metadata.yaml was rewritten).
    :param messages: messages in the recovered file.
    :param chunks: complete chunks read from the damaged file.
    :param bytes_read: bytes of the damaged file used.
    :param bytes_discarded: bytes after the last complete record (lost data).
    :param stop_reason: why reading stopped.
    :param original_path: where the damaged file was kept ('' if not kept).
    """

    mcap_path: str
    was_complete: bool
    messages: int
    chunks: int
    bytes_read: int
    bytes_discarded: int
    stop_reason: str
    original_path: str = ''


_RECORD_TYPES = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}


def _read_record(opcode: int, length: int, stream: ReadDataStream) -> Any:
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, length)
    record_type = _RECORD_TYPES.get(opcode)
    return None if record_type is None else record_type.read(stream)


def _scan_records(data: bytes) -> tuple[list[Any], int, int, str, bool]:
    """Parse complete top-level records of a possibly truncated MCAP byte string.

    :return: (inner records in file order, chunks, bytes used, stop reason, footer found).
    """
    if not data.startswith(MCAP_MAGIC):
        raise ValueError('not an MCAP file (bad magic)')
    offset = len(MCAP_MAGIC)
    records: list[Any] = []
    chunks = 0
    size = len(data)
    while True:
        if offset == size:
            return records, chunks, offset, 'file ends after a complete record', False
        if offset + 9 > size:
            return records, chunks, offset, 'file ends inside a record header', False
        opcode, length = struct.unpack_from('<BQ', data, offset)
        end = offset + 9 + length
        if end > size:
            return records, chunks, offset, f'truncated record (opcode 0x{opcode:02x})', False
        stream = ReadDataStream(io.BytesIO(data[offset + 9:end]))
        try:
            record = _read_record(opcode, length, stream)
        except (McapError, ValueError, struct.error, UnicodeDecodeError) as err:
            return records, chunks, offset, f'unreadable record: {err}', False
        parsed = [] if record is None else [record]
        for record in parsed:
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as err:  # noqa: BLE001 - any decode error ends the data
                    return records, chunks, offset, f'corrupt chunk: {err}', False
                records.extend(inner)
                chunks += 1
            elif isinstance(record, (DataEnd, Footer)):
                # Complete if the file ends with a footer record and the closing magic.
                footer_at = size - len(MCAP_MAGIC) - 29
                complete = (data.endswith(MCAP_MAGIC) and footer_at >= end
                            and data[footer_at] == Opcode.FOOTER)
                return records, chunks, end, 'data end reached', complete
            else:
                records.append(record)
        offset = end


def recover(bag_dir: str, keep_original: bool = True) -> RecoveryResult:
    """Make a killed recording readable again: rewrite its MCAP file whole, and metadata.yaml.

    Reads the file up to its last complete chunk (schemas, channels and messages of every
    complete record, CRC-checked), writes a new complete file (chunks, summary, indexes,
    the rosbag2 metadata record) in its place, and writes metadata.yaml from it. A file that
    is already complete is left alone and only metadata.yaml is rewritten (like
    ``ros2 bag reindex``).

    :param bag_dir: the bag directory (one .mcap file).
    :param keep_original: keep the damaged file as ``<file>.damaged``.
    :return: what was recovered.
    :raises FileNotFoundError: if there is no .mcap file.
    :raises ValueError: if the file is not MCAP.
    """
    files = bag_files(bag_dir)
    if len(files) != 1:
        raise ValueError(f'recover handles one .mcap file per bag, found {files}')
    mcap_path = files[0]
    with open(mcap_path, 'rb') as f:
        data = f.read()
    records, chunks, used, reason, footer = _scan_records(data)
    custom_data = None
    try:
        old = read_metadata_yaml(bag_dir)
        custom_data = old.get('custom_data') or None
    except (FileNotFoundError, ValueError):
        pass
    if footer:
        info = bag_info_from_file(mcap_path, custom_data=custom_data)
        _write_text_atomic(os.path.join(bag_dir, METADATA_FILENAME), dump_metadata_yaml(info))
        return RecoveryResult(mcap_path, True, info['message_count'], chunks, len(data), 0,
                              'file complete')
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    extra_metadata: list[Metadata] = []
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append(record)
        elif isinstance(record, Metadata) and record.name != 'rosbag2':
            extra_metadata.append(record)
    tmp_path = mcap_path + '.recovering'
    if os.path.exists(tmp_path):
        os.remove(tmp_path)
    with open(tmp_path, 'xb') as stream:
        writer = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}
        topics: dict[int, TopicInfo] = {}
        for sid, schema in schemas.items():
            schema_map[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        for cid, channel in channels.items():
            channel_map[cid] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_map.get(channel.schema_id, 0),
                dict(channel.metadata))
            schema = schemas.get(channel.schema_id)
            topics[cid] = TopicInfo(
                name=channel.topic, type=schema.name if schema else '',
                offered_qos_profiles=parse_qos_profiles(
                    channel.metadata.get('offered_qos_profiles', '')),
                type_description_hash=channel.metadata.get('topic_type_hash', ''),
                serialization_format=channel.message_encoding)
        start_ns, end_ns, count = 0, 0, 0
        for message in messages:
            if message.channel_id not in channel_map:
                continue
            writer.add_message(channel_map[message.channel_id], message.log_time,
                               message.data, message.publish_time, message.sequence)
            topics[message.channel_id].message_count += 1
            if count == 0 or message.log_time < start_ns:
                start_ns = message.log_time
            end_ns = max(end_ns, message.log_time)
            count += 1
        info = build_bag_info(list(topics.values()), os.path.basename(mcap_path), start_ns,
                              end_ns, count, custom_data)
        for record in extra_metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        writer.add_metadata('rosbag2', {
            'serialized_metadata': yaml.dump(info, Dumper=_MetadataDumper,
                                             default_flow_style=False, sort_keys=False,
                                             width=1 << 16),
            'ROS_DISTRO': ROS_DISTRO,
        })
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
    original = ''
    if keep_original:
        original = mcap_path + '.damaged'
        os.replace(mcap_path, original)
    os.replace(tmp_path, mcap_path)
    _write_text_atomic(os.path.join(bag_dir, METADATA_FILENAME), dump_metadata_yaml(info))
    return RecoveryResult(mcap_path, False, count, chunks, used, len(data) - used, reason,
                          original)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def format_info(bag: str) -> str:
    """Return a short human summary of a bag (like ``ros2 bag info``).

    :param bag: a bag directory or .mcap file.
    :return: the text.
    """
    reader = BagReader(bag)
    first, last = reader.time_range_ns()
    lines = [
        f'Files:    {", ".join(os.path.basename(p) for p in reader.files)}',
        f'Duration: {(last - first) / 1e9:.3f} s',
        f'Start:    {first / 1e9:.9f}',
        f'Messages: {reader.message_count}',
        'Topics:',
    ]
    for topic in reader.topics.values():
        lines.append(f'  {topic.name} | {topic.type} | {topic.message_count} msgs')
    return '\n'.join(lines)


def bag_main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``info BAG`` and ``recover BAG``.

    :param argv: arguments (default: sys.argv[1:]).
    :return: exit code.
    """
    parser = argparse.ArgumentParser(prog='bag', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    p_info = sub.add_parser('info', help='summarize a bag')
    p_info.add_argument('bag')
    p_rec = sub.add_parser('recover', help='rewrite a killed recording whole')
    p_rec.add_argument('bag')
    p_rec.add_argument('--no-keep', action='store_true',
                       help='do not keep the damaged file as <file>.damaged')
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            print(format_info(args.bag))
        else:
            result = recover(args.bag, keep_original=not args.no_keep)
            print(f'{result.mcap_path}: {result.messages} messages in {result.chunks} '
                  f'complete chunks recovered; {result.bytes_discarded} bytes discarded '
                  f'({result.stop_reason})')
    except (OSError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(bag_main())
