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

Modules, one concern each: ``qos`` (QoS profiles in rosbag2's YAML), ``schemas`` (.msg
definitions with dependencies, type hashes, header stamps), ``metadata`` (metadata.yaml and the
``rosbag2`` record), ``writer`` (BagWriter), ``reader`` (BagReader), ``recovery`` (recover),
``cli`` (``python -m fourwia_bringup.bag info|recover BAG``). The names below are the package's
API.
"""

from fourwia_bringup.bag.metadata import (
    METADATA_FILENAME,
    TopicInfo,
    build_bag_info,
    default_bag_name,
    dump_metadata_yaml,
    read_metadata_yaml,
    topics_from_info,
    write_metadata_yaml,
)
from fourwia_bringup.bag.qos import (
    adapt_offer_to_recorded_offers,
    default_qos_profile,
    normalize_qos_profile,
    parse_qos_profiles,
    serialize_qos_profiles,
)
from fourwia_bringup.bag.reader import BagMessage, BagReader, bag_files, bag_info_from_file
from fourwia_bringup.bag.recovery import RecoveryResult, recover
from fourwia_bringup.bag.schemas import (
    MessageDefinitionCache,
    find_interface_file,
    full_type_name,
    header_stamp_ns,
    msg_dependencies,
    split_type_name,
    stamp_from_cdr,
)
from fourwia_bringup.bag.writer import BagWriter

__all__ = [
    'METADATA_FILENAME', 'BagMessage', 'BagReader', 'BagWriter', 'MessageDefinitionCache',
    'RecoveryResult', 'TopicInfo', 'adapt_offer_to_recorded_offers', 'bag_files',
    'bag_info_from_file', 'build_bag_info', 'default_bag_name', 'default_qos_profile',
    'dump_metadata_yaml', 'find_interface_file', 'full_type_name', 'header_stamp_ns',
    'msg_dependencies', 'normalize_qos_profile', 'parse_qos_profiles', 'read_metadata_yaml',
    'recover', 'serialize_qos_profiles', 'split_type_name', 'stamp_from_cdr', 'topics_from_info',
    'write_metadata_yaml',
]
