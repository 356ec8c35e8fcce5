"""``composed``: the plant, diagnosis and controller nodes in one process on one executor.

The rclpy counterpart of an rclcpp component container: the same node classes the split graph
runs as three processes, created one after the other and spun together by
:func:`fourwia_ros.run.run_nodes` (one executor, the first node's ``executor`` parameter;
messages still go through the middleware, so every node sees exactly what it sees split).
It lives in fourwia_bringup because it imports the simulated plant; an onboard container would
compose diagnosis and controller the same way.

    install/fourwia_bringup/lib/fourwia_bringup/composed [--nodes plant,diagnosis,controller] \\
        --ros-args --params-file run.yaml

``--ros-args`` apply to every node of the process; a parameter file keyed by node name
(``/plant_node:``, ``/diagnosis_node:``, ``/controller_node:``) gives each node its own, as
``scripts/bringup.py --process composed`` writes it. The runner only creates and spins the
nodes: whoever manages their states does so through their own services.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any, Callable, Sequence

from rclpy.utilities import remove_ros_args

from fourwia_ros.run import run_nodes

NODE_CLASSES = {
    'plant': ('fourwia_plant.plant_node', 'PlantNode'),
    'diagnosis': ('fourwia_diagnosis.diagnosis_node', 'DiagnosisNode'),
    'controller': ('fourwia_ftc.controller_node', 'ControllerNode'),
}
"""Role -> (module, class) of the nodes this executable can compose, in start order."""

NODE_NAMES = {'plant': 'plant_node', 'diagnosis': 'diagnosis_node',
              'controller': 'controller_node'}
"""Role -> the node's name (the key of its section in a node-keyed parameter file)."""


def factories(roles: Sequence[str]) -> list[Callable[[], Any]]:
    """Node factories for these roles (each imports its node class when called).

    :raises ValueError: an unknown or repeated role.
    """
    unknown = [r for r in roles if r not in NODE_CLASSES]
    if unknown or len(set(roles)) != len(roles) or not roles:
        raise ValueError(f'--nodes {",".join(roles)}: give distinct roles out of '
                         f'{",".join(NODE_CLASSES)}')

    def factory(module: str, cls: str) -> Callable[[], Any]:
        return lambda: getattr(importlib.import_module(module), cls)()

    return [factory(*NODE_CLASSES[r]) for r in roles]


def main(args: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    ap = argparse.ArgumentParser(prog='composed', description=__doc__.split('\n')[0])
    ap.add_argument('--nodes', default=','.join(NODE_CLASSES),
                    help='comma-separated roles to compose (default: '
                    f'{",".join(NODE_CLASSES)})')
    opts = ap.parse_args(remove_ros_args(argv)[1:])
    try:
        made = factories([r.strip() for r in opts.nodes.split(',') if r.strip()])
    except ValueError as err:
        print(f'[fatal] {err}', file=sys.stderr, flush=True)
        return 2
    return run_nodes(made, argv, name='composed')


if __name__ == '__main__':
    sys.exit(main())
