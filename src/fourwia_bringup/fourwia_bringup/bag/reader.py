"""BagReader: topics, counts and messages of a bag from its MCAP summary (no rclpy)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import dataclasses
import os
import struct
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Schema

from fourwia_bringup.bag.metadata import TopicInfo, build_bag_info, read_metadata_yaml
from fourwia_bringup.bag.qos import parse_qos_profiles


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


def topic_info_from_channel(channel: Channel, schema: Schema | None) -> TopicInfo:
    """The topic a rosbag2 MCAP channel records (message count 0: the caller counts).

    :param channel: the channel record (metadata ``offered_qos_profiles``, ``topic_type_hash``).
    :param schema: its schema record (None if the channel has none).
    :return: the topic.
    """
    return TopicInfo(
        name=channel.topic, type=schema.name if schema else '',
        offered_qos_profiles=parse_qos_profiles(channel.metadata.get('offered_qos_profiles', '')),
        type_description_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding)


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
                    info = topic_info_from_channel(channel, schema)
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
