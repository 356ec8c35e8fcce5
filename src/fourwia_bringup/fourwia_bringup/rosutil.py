"""rclpy helpers shared by the recorder, the player and the live view: QoS <-> rosbag2 dicts,
message classes, hidden topics."""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from fourwia_bringup.bag import normalize_qos_profile, split_type_name

_INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE


def is_hidden_topic(topic: str) -> bool:
    """True for a hidden topic: a path component starting with '_' (ROS 2 convention)."""
    return any(part.startswith('_') for part in topic.split('/') if part)


def message_class(type_name: str) -> type:
    """Import the Python class of a message type.

    :param type_name: ``pkg/msg/Type`` or ``pkg/Type``.
    :return: the class.
    :raises ImportError: if the package's Python module is not importable.
    :raises ValueError: if the name is malformed.
    """
    package, namespace, name = split_type_name(type_name)
    module = importlib.import_module(f'{package}.{namespace}')
    try:
        return getattr(module, name)
    except AttributeError as err:
        raise ImportError(f'{package}.{namespace} has no type {name}') from err


def _duration_dict(duration: Duration) -> dict[str, int]:
    ns = int(duration.nanoseconds)
    if ns < 0 or ns >= _INFINITE_NS:
        ns = _INFINITE_NS
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """Convert an rclpy QoS profile (e.g. a publisher's offered QoS) to rosbag2's dict.

    :param qos: the profile.
    :return: a version-9 rosbag2 QoS dict.
    """
    return normalize_qos_profile({
        'history': int(qos.history),
        'depth': int(qos.depth),
        'reliability': int(qos.reliability),
        'durability': int(qos.durability),
        'deadline': _duration_dict(qos.deadline),
        'lifespan': _duration_dict(qos.lifespan),
        'liveliness': int(qos.liveliness),
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    })


_HISTORY = {'system_default': HistoryPolicy.SYSTEM_DEFAULT, 'keep_last': HistoryPolicy.KEEP_LAST,
            'keep_all': HistoryPolicy.KEEP_ALL, 'unknown': HistoryPolicy.KEEP_LAST}
_RELIABILITY = {'system_default': ReliabilityPolicy.SYSTEM_DEFAULT,
                'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT,
                'unknown': ReliabilityPolicy.SYSTEM_DEFAULT,
                'best_available': ReliabilityPolicy.BEST_AVAILABLE}
_DURABILITY = {'system_default': DurabilityPolicy.SYSTEM_DEFAULT,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL,
               'volatile': DurabilityPolicy.VOLATILE,
               'unknown': DurabilityPolicy.SYSTEM_DEFAULT,
               'best_available': DurabilityPolicy.BEST_AVAILABLE}
_LIVELINESS = {'system_default': LivelinessPolicy.SYSTEM_DEFAULT,
               'automatic': LivelinessPolicy.AUTOMATIC,
               'manual_by_topic': LivelinessPolicy.MANUAL_BY_TOPIC,
               'unknown': LivelinessPolicy.SYSTEM_DEFAULT,
               'best_available': LivelinessPolicy.BEST_AVAILABLE}


def _duration(value: dict[str, int]) -> Duration:
    ns = int(value['sec']) * 1_000_000_000 + int(value['nsec'])
    # Infinite (and the Foxy-era spellings of it) -> 0, rclpy's "use the default" = infinite.
    if ns >= _INFINITE_NS or value['sec'] >= 0x7FFFFFFF:
        ns = 0
    return Duration(nanoseconds=ns)


def qos_from_dict(profile: dict[str, Any], depth: int | None = None) -> QoSProfile:
    """Build an rclpy QoS profile from a rosbag2 dict.

    :param profile: rosbag2 QoS dict (any metadata version).
    :param depth: if given, keep_last with this depth (history from the dict otherwise).
    :return: the profile.
    """
    p = normalize_qos_profile(profile)
    history = _HISTORY[p['history']]
    qdepth = int(p['depth']) if p['depth'] > 0 else 10
    if depth is not None:
        history, qdepth = HistoryPolicy.KEEP_LAST, int(depth)
    return QoSProfile(
        history=history, depth=qdepth, reliability=_RELIABILITY[p['reliability']],
        durability=_DURABILITY[p['durability']], deadline=_duration(p['deadline']),
        lifespan=_duration(p['lifespan']), liveliness=_LIVELINESS[p['liveliness']],
        liveliness_lease_duration=_duration(p['liveliness_lease_duration']),
        avoid_ros_namespace_conventions=p['avoid_ros_namespace_conventions'])


def adapt_request_to_offers(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """Choose a subscription QoS that matches every publisher, as rosbag2's recorder does.

    Reliable only if every publisher is reliable; transient_local only if every publisher
    is; deadline and liveliness left at defaults (compatible with any offer).

    :param offered: the publishers' QoS profiles.
    :param depth: keep_last depth of the subscription.
    :return: the request profile (reliable + volatile if there are no publishers).
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    transient = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)
