#!/usr/bin/env python3
"""Two namespaced graphs at once beside busy-loop processes: does every consumer get every
message? (issue 15; fourwia_bringup.delivery)

    source scripts/env.sh
    scripts/delivery_check.py [--rounds 3] [--busy 2] [--executor events|single] [--json F]

Exit 0 when no round lost anything, 1 otherwise.
"""

import sys

try:
    from fourwia_bringup.delivery import main
except ImportError as err:
    sys.exit(f'delivery_check.py: error: the workspace is not on the path ({err}): run '
             '`bash scripts/setup.sh` and `source scripts/env.sh` first')

if __name__ == '__main__':
    sys.exit(main())
