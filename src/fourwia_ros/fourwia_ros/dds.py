"""The middleware settings of a fourwia process that ROS QoS cannot express (no rclpy import).

rmw_fastrtps (Jazzy's default middleware, Fast DDS 2.14) takes them from an XML profiles file
named by the environment variable :data:`PROFILES_ENV`, read once per process when the first
participant is created, i.e. at the first ``rclpy.init``. :func:`use_fourwia_profiles` points
that variable at ``fourwia_ros/config/fastdds_profiles.xml`` before then; every fourwia entry
point calls it (nodes, composed process, bringup's monitor, recorder, replay, re-diagnosis, live
view, lifecycle manager), and :func:`dds_environment` gives the same setting to the processes
bringup starts.

What the file changes, and why: a reliable writer's HEARTBEAT period, 3 s by default, is 50 ms.
A sample lost in transport under CPU load (a shared-memory port or socket buffer full while
the reading process is descheduled) is resent only after the reader answers a HEARTBEAT, and a
reliable reader holds every newer sample of that writer until the gap is filled. With 3 s, a
recorder or monitor of a lockstep run saw the first 0.6 s and nothing more before the writers
exited (README "Events executor everywhere", measured there).

A profiles file the user names already is kept (theirs may configure more; it should then set
the same period), and nothing is set for another middleware (``RMW_IMPLEMENTATION`` not
``rmw_fastrtps_*``), which does not read this file.
"""

from __future__ import annotations

import os
from typing import Mapping, MutableMapping

PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
"""The variable Fast DDS 2.x reads its default XML profiles file from."""

PROFILES_FILE = 'fastdds_profiles.xml'
"""The profiles file's name in fourwia_ros's config directory."""


def profiles_path() -> str:
    """Absolute path of fourwia_ros's Fast DDS profiles file (installed share, else source).

    :raises FileNotFoundError: the file is missing (a broken install).
    """
    from fourwia_model.params import config_dir

    path = os.path.join(config_dir('fourwia_ros'), PROFILES_FILE)
    if not os.path.isfile(path):
        raise FileNotFoundError(f'Fast DDS profiles file {path} is missing: rerun '
                                'scripts/setup.sh')
    return path


def uses_fast_dds(env: Mapping[str, str]) -> bool:
    """True when the process will run on rmw_fastrtps (the default when none is named)."""
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    return not rmw or rmw.startswith('rmw_fastrtps')


def dds_environment(env: Mapping[str, str]) -> dict[str, str]:
    """The variables to add to ``env`` for a fourwia process: {PROFILES_ENV: path}, or {} when
    ``env`` names a profiles file already or another middleware."""
    if not uses_fast_dds(env) or env.get(PROFILES_ENV):
        return {}
    return {PROFILES_ENV: profiles_path()}


def use_fourwia_profiles(env: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Put :func:`dds_environment` into ``env`` (default: this process's ``os.environ``, which
    Fast DDS reads at the first ``rclpy.init``); return what was added."""
    target = os.environ if env is None else env
    extra = dds_environment(target)
    target.update(extra)
    return extra
