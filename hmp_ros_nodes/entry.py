"""The shared body of every node's ``main``: init, run, report, shut down."""

from __future__ import annotations

import sys
from typing import Callable, List, Optional, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def run_node(name: str, make_node: Callable[[], Node], spin: Callable[[Node], None],
             errors: Tuple[Type[BaseException], ...], args: Optional[List[str]] = None) -> int:
    """Create the node and ``spin`` it; 0 on a clean end or Ctrl-C, 1 with one
    error line for the expected start-up ``errors``."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        spin(node)
        return 0
    except errors as err:
        print(f'{name}: error: {err}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
