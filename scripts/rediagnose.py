#!/usr/bin/env python3
"""Re-diagnose a recorded run: replay its sensors and commands into a fresh diagnosis_node.

    source scripts/env.sh
    scripts/rediagnose.py BAG [--atol X] [--param NAME=VALUE ...] [--json FILE]

Lockstep replay; the answers are paired with the recorded /fault_diagnosis by header stamp and
compared (exit 0: they agree, 1: they do not, 2: bad input). See --help.
"""

import sys

try:
    from fourwia_bringup.rediagnose import main
except ImportError as err:
    sys.exit(f'rediagnose.py: error: the workspace is not on the path ({err}): run '
             '`bash scripts/setup.sh` and `source scripts/env.sh` first')

if __name__ == '__main__':
    sys.exit(main())
