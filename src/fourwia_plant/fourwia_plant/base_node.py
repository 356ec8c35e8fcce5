"""Shared rclpy glue for the fourwia nodes: the Jazzy main() shape and parameter helpers.

Only node modules import this file; the algorithm cores never import rclpy.
"""

from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class ParameterError(ValueError):
    """A parameter value that the node refuses, with the reason."""


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create a node, spin it until SIGINT/SIGTERM, and shut down cleanly.

    :param make_node: builds the node (after rclpy.init).
    :param args: command-line arguments (default: sys.argv).
    :return: process exit code: 0 on a clean shutdown, 2 on refused parameters.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as err:
        print(f'[fatal] invalid parameter: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
