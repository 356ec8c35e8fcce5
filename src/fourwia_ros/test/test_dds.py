"""fourwia_ros.dds: the Fast DDS profiles file every fourwia process runs with."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

from fourwia_ros.dds import (
    PROFILES_ENV,
    dds_environment,
    profiles_path,
    use_fourwia_profiles,
    uses_fast_dds,
)

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def default_profile_duration_s(path: str, kind: str, element: str) -> float:
    """A duration of the one default profile of ``kind`` (data_writer, participant)."""
    root = ET.parse(path).getroot()
    profiles = [w for w in root.findall(f'p:{kind}', NS) if w.get('is_default_profile') == 'true']
    assert len(profiles) == 1, f'one default {kind} profile'
    period = profiles[0].find(element, NS)
    return int(period.find('p:sec', NS).text) + int(period.find('p:nanosec', NS).text) * 1e-9


def test_the_profiles_file_makes_reliable_writers_repair_within_a_tenth_of_a_second():
    path = profiles_path()
    assert os.path.isabs(path) and os.path.isfile(path)
    # Fast DDS's default: 3 s
    assert 0.0 < default_profile_duration_s(path, 'data_writer',
                                            'p:times/p:heartbeatPeriod') <= 0.1


def test_environment_names_the_file_for_fast_dds_only_and_keeps_a_users_own():
    assert dds_environment({}) == {PROFILES_ENV: profiles_path()}
    assert dds_environment({'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}) == {
        PROFILES_ENV: profiles_path()}
    assert dds_environment({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}) == {}
    assert dds_environment({PROFILES_ENV: '/etc/my_profiles.xml'}) == {}
    assert uses_fast_dds({'RMW_IMPLEMENTATION': ' '}) and not uses_fast_dds(
        {'RMW_IMPLEMENTATION': 'rmw_zenoh_cpp'})
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'}
    assert use_fourwia_profiles(env) == {PROFILES_ENV: profiles_path()}
    assert env[PROFILES_ENV] == profiles_path()
    assert use_fourwia_profiles(env) == {}           # set once, then kept


def test_fast_dds_loads_the_file_without_an_error(tmp_path):
    """The file is read by the middleware itself (a profile it cannot parse is reported by its
    XML parser, on stdout, and ignored: the old 3 s period would silently come back)."""
    code = ('import rclpy; from std_msgs.msg import Header; rclpy.init(); '
            "n = rclpy.create_node('dds_profile_probe'); "
            "n.create_publisher(Header, 'dds_profile_probe', 10); print('created')")
    env = {**os.environ, 'ROS_DOMAIN_ID': '232', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}

    def run(path: str) -> str:
        out = subprocess.run([sys.executable, '-c', code], env={**env, PROFILES_ENV: path},
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and 'created' in out.stdout, out.stdout + out.stderr
        return out.stdout + out.stderr

    said = run(profiles_path())
    assert 'XMLPARSER' not in said and 'Error' not in said, said
    # the check can fail: the same file with a misspelt element is reported
    broken = tmp_path / 'broken.xml'
    text = open(profiles_path(), encoding='utf-8').read()
    broken.write_text(text.replace('heartbeatPeriod>', 'heartbeatPeriodX>'))
    assert 'XMLPARSER' in run(str(broken))
