#!/usr/bin/env python3
"""Run a fourwia scenario through the node graph: three processes over DDS.

    source scripts/env.sh
    scripts/bringup.py --scenario j-turn --summary s.json [--record bags/] [--clock realtime]

Options as scripts/simulate.py plus --clock, --rate, --executor, --wire, --profile, --domain-id,
--record, --vehicle, --namespace (see --help). The nodes, their parameters and remaps come from
src/fourwia_bringup/launch/fourwia.launch.yaml (the file `ros2 launch` runs on a ROS install).
"""

import sys

try:
    from fourwia_bringup.bringup import main
except ImportError as err:
    sys.exit(f'bringup.py: error: the workspace is not on the path ({err}): run '
             '`bash scripts/setup.sh` and `source scripts/env.sh` first')

if __name__ == '__main__':
    sys.exit(main())
