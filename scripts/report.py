#!/usr/bin/env python3
"""Plots (PNG) and summary of a recorded run: scripts/report.py BAG --out DIR.

    source scripts/env.sh
    scripts/bringup.py --scenario j-turn --record bags/jturn
    scripts/report.py bags/jturn --out report/

Scored with the same code as scripts/bringup.py (fourwia_eval.closed_loop.summarize) and the
options recorded in the bag. See --help.
"""

import sys

try:
    from fourwia_bringup.report import main
except ImportError as err:
    sys.exit(f'report.py: error: the workspace is not on the path ({err}): run '
             '`bash scripts/setup.sh` and `source scripts/env.sh` first')

if __name__ == '__main__':
    sys.exit(main())
