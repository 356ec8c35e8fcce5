"""metadata.yaml of a bag (rosbag2_bagfile_information, version 9): build, write, read.

The same mapping, without the top key, is the ``serialized_metadata`` of the MCAP metadata
record named ``rosbag2``. Written as yaml-cpp writes it (lists indented under their key, None as
``~``). Pure Python (pyyaml).
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import datetime
import os
from typing import Any

import yaml

from fourwia_bringup.bag.qos import normalize_qos_profile, parse_qos_profiles

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
METADATA_FILENAME = 'metadata.yaml'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'


class _MetadataDumper(yaml.SafeDumper):
    """A dumper that indents lists under their key and writes None as '~' (yaml-cpp style)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> Any:
        return super().increase_indent(flow, False)


_MetadataDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def _dump(data: Any) -> str:
    return yaml.dump(data, Dumper=_MetadataDumper, default_flow_style=False, sort_keys=False,
                     width=1 << 16)


def dump_metadata_yaml(info: dict[str, Any]) -> str:
    """Render bag information as metadata.yaml text.

    :param info: the rosbag2_bagfile_information mapping.
    :return: YAML text with the top key ``rosbag2_bagfile_information``.
    """
    return _dump({'rosbag2_bagfile_information': info})


def rosbag2_metadata_record(info: dict[str, Any]) -> dict[str, str]:
    """The MCAP metadata record named ``rosbag2`` that closes a bag file.

    :param info: the rosbag2_bagfile_information mapping.
    :return: ``serialized_metadata`` (the mapping as YAML, without the top key) and
        ``ROS_DISTRO``.
    """
    return {'serialized_metadata': _dump(info), 'ROS_DISTRO': ROS_DISTRO}


def write_metadata_yaml(bag_dir: str, info: dict[str, Any]) -> None:
    """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, fsync, rename).

    :param bag_dir: the bag directory.
    :param info: the rosbag2_bagfile_information mapping.
    """
    path = os.path.join(bag_dir, METADATA_FILENAME)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(dump_metadata_yaml(info))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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

