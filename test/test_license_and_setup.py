"""The LICENSE file, and setup.sh building src/tf2_msgs only where no underlay has tf2_msgs."""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess

REPO = Path(__file__).resolve().parents[1]


def test_license_is_the_apache_2_text_the_packages_declare():
    text = (REPO / 'LICENSE').read_text()
    assert text.split()[:4] == ['Apache', 'License', 'Version', '2.0,']
    assert 'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION' in text
    assert 'END OF TERMS AND CONDITIONS' in text
    assert len(re.findall(r'^\s+\d+\. [A-Z]', text, re.M)) == 9      # sections 1..9
    for xml in sorted(REPO.glob('src/*/package.xml')):
        assert '<license>Apache-2.0</license>' in xml.read_text(), xml


def _gate(prefixes: list[str], root: Path = REPO) -> bool:
    """Run setup.sh's have_underlay_pkg on an AMENT_PREFIX_PATH (workspace at root)."""
    script = (REPO / 'scripts' / 'setup.sh').read_text()
    body = re.search(r'^have_underlay_pkg\(\) \{\n.*?^\}\n', script, re.M | re.S)
    assert body, 'have_underlay_pkg not found in setup.sh'
    cmd = f'root={root}\n{body.group(0)}have_underlay_pkg tf2_msgs'
    env = dict(os.environ, AMENT_PREFIX_PATH=':'.join(prefixes))
    return subprocess.run(['bash', '-c', cmd], env=env).returncode == 0


def _prefix_with_tf2_msgs(path: Path) -> Path:
    index = path / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'tf2_msgs').write_text('')
    return path


def test_tf2_msgs_gate(tmp_path):
    system = _prefix_with_tf2_msgs(tmp_path / 'opt_ros_jazzy')
    bare = tmp_path / 'venv'
    (bare / 'share').mkdir(parents=True)
    ws = tmp_path / 'ws'
    own = _prefix_with_tf2_msgs(ws / 'install' / 'tf2_msgs')
    assert _gate([str(system)], ws)                   # a ROS install has it: skip ours
    assert not _gate([str(bare)], ws)                 # the wheels have none: build ours
    assert not _gate([str(own), str(bare)], ws)       # our own build does not count
    assert _gate([str(own), str(system)], ws)
    assert not _gate([], ws)
