"""Recovery of a killed recording: the MCAP file rewritten whole from its complete chunks."""

from __future__ import annotations

import dataclasses
import io
import os
import struct
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from fourwia_bringup.bag.metadata import (
    TopicInfo,
    build_bag_info,
    read_metadata_yaml,
    write_metadata_yaml,
)
from fourwia_bringup.bag.reader import bag_files, bag_info_from_file, topic_info_from_channel
from fourwia_bringup.bag.writer import finish_mcap, start_mcap

MCAP_MAGIC = b'\x89MCAP0\r\n'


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
        write_metadata_yaml(bag_dir, info)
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
        writer = start_mcap(stream)
        schema_map: dict[int, int] = {}
        channel_map: dict[int, int] = {}
        topics: dict[int, TopicInfo] = {}
        for sid, schema in schemas.items():
            schema_map[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        for cid, channel in channels.items():
            channel_map[cid] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_map.get(channel.schema_id, 0),
                dict(channel.metadata))
            topics[cid] = topic_info_from_channel(channel, schemas.get(channel.schema_id))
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
        finish_mcap(writer, stream, info)
    original = ''
    if keep_original:
        original = mcap_path + '.damaged'
        os.replace(mcap_path, original)
    os.replace(tmp_path, mcap_path)
    write_metadata_yaml(bag_dir, info)
    return RecoveryResult(mcap_path, False, count, chunks, used, len(data) - used, reason,
                          original)
