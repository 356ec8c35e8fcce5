"""BagWriter: a rosbag2 MCAP bag directory written as ``ros2 bag record -s mcap`` writes it."""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import os
import threading
import time
from typing import IO, Any, Self

from mcap.writer import CompressionType, Writer

from fourwia_bringup.bag.metadata import (
    SERIALIZATION_FORMAT,
    TopicInfo,
    build_bag_info,
    default_bag_name,
    rosbag2_metadata_record,
    write_metadata_yaml,
)
from fourwia_bringup.bag.qos import normalize_qos_profile, serialize_qos_profiles
from fourwia_bringup.bag.schemas import (
    SCHEMA_ENCODING,
    MessageDefinitionCache,
    full_type_name,
    stamp_from_cdr,
)

PROFILE = 'ros2'
LIBRARY = 'fourwia_bringup.bag'
DEFAULT_CHUNK_SIZE = 768 * 1024  # bytes: the MCAP C++ writer's default, used by rosbag2
DEFAULT_FLUSH_INTERVAL_S = 1.0

_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}


def start_mcap(stream: IO[bytes], chunk_size: int = DEFAULT_CHUNK_SIZE,
               compression: str = 'zstd') -> Writer:
    """Start an MCAP file of profile ``ros2`` on a binary stream.

    :param stream: where the file goes.
    :param chunk_size: chunk size in bytes (uncompressed) before a chunk is closed.
    :param compression: chunk compression, 'zstd', 'lz4' or 'none'.
    :return: the started writer.
    """
    writer = Writer(stream, chunk_size=int(chunk_size), compression=_COMPRESSIONS[compression])
    writer.start(profile=PROFILE, library=LIBRARY)
    return writer


def finish_mcap(writer: Writer, stream: IO[bytes], info: dict[str, Any]) -> None:
    """Close an MCAP file as rosbag2 does: the ``rosbag2`` metadata record, summary, index.

    The stream is flushed and fsynced (not closed).

    :param writer: the writer of :func:`start_mcap`.
    :param stream: its stream (a real file).
    :param info: the bag's rosbag2_bagfile_information.
    """
    writer.add_metadata('rosbag2', rosbag2_metadata_record(info))
    writer.finish()
    stream.flush()
    os.fsync(stream.fileno())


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
        self._writer = start_mcap(self._stream, chunk_size, compression)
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
            finish_mcap(self._writer, self._stream, info)
            self._stream.close()
            write_metadata_yaml(self.path, info)
            self.info = info
            return info

