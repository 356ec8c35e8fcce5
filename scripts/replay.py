#!/usr/bin/env python3
"""Replay a bag recorded by scripts/bringup.py --record (or the recorder): republish it.

    source scripts/env.sh
    scripts/replay.py BAG [--rate X] [--clock [HZ]] [--topics T ...] [--start S] [--loop]
        [--lockstep-ack TOPIC --lockstep-trigger T ...]

Timed like `ros2 bag play` (QoS from the recorded offers, waits for subscribers before the
first message), or in lockstep with a node under test. See --help.
"""

import sys

try:
    from fourwia_bringup.replay import main
except ImportError as err:
    sys.exit(f'replay.py: error: the workspace is not on the path ({err}): run '
             '`bash scripts/setup.sh` and `source scripts/env.sh` first')

if __name__ == '__main__':
    sys.exit(main())
