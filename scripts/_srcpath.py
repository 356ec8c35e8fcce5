"""Make the workspace packages importable when a script runs from a plain source checkout.

With `source scripts/env.sh` the packages import from the colcon overlay; without it (or for a
script that must run the checked-out code) their source folders under src/ go on sys.path.
"""

import importlib.util
import os
import sys

_SRC = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'src'))


def add_source_paths(*packages: str, prefer_source: bool = False) -> None:
    """Put src/<package> first on sys.path for each package that does not import otherwise.

    :param packages: package names; none = every package under src/
    :param prefer_source: put it there even when the package imports (run the source tree)
    """
    if not packages:
        packages = tuple(sorted(name for name in os.listdir(_SRC) if name.startswith('fourwia_')))
    for pkg in packages:
        path = os.path.join(_SRC, pkg)
        if not os.path.isdir(path) or path in sys.path:
            continue
        if prefer_source or importlib.util.find_spec(pkg) is None:
            sys.path.insert(0, path)
