"""QoS profiles as rosbag2 (Jazzy, metadata version 9) writes them in a bag.

Each topic's ``offered_qos_profiles``: in metadata.yaml a list of mappings, in the MCAP channel
metadata the same list as YAML text. Pure Python (pyyaml).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

# rmw's spelling of an infinite duration (RMW_DURATION_INFINITE = INT64_MAX ns) in rosbag2 YAML.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}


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
