"""``python -m fourwia_bringup.bag info|recover BAG`` (see :mod:`fourwia_bringup.bag.cli`)."""

import sys

from fourwia_bringup.bag.cli import main

sys.exit(main())
