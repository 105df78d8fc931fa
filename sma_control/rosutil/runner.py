"""
One way to run a node: init, spin, clean shutdown on SIGINT and SIGTERM.

Every executable's ``main`` is ``run_node(SomeNode)``.  A node may define
``on_shutdown()``; it is called before the node is destroyed whatever ended
the spin (signal, exception, external shutdown), which is where the
hardware and the simulator write 0 A.
"""
import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

#: seconds between checks for SIGINT/SIGTERM while idle
SIGNAL_LATENCY = 0.05


def run_node(factory: Callable[..., Node], args: Optional[List[str]] = None) -> int:
    """Create the node from ``factory`` and spin it until shutdown; return an exit code."""
    argv = sys.argv if args is None else args
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    stop = []

    def _stop(signum, _frame):
        stop.append(signum)

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # spin_once with a short timeout so that a signal is acted on within
        # SIGNAL_LATENCY even when no callback is due.
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_LATENCY)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigurationError as exc:
        print(f'[{getattr(node, "get_name", lambda: "sma_control")()}] error: {exc}',
              file=sys.stderr)
        code = 2
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            hook = getattr(node, 'on_shutdown', None)
            if callable(hook):
                hook()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


class ConfigurationError(RuntimeError):
    """A node cannot start with the parameters it was given (the message says why)."""


def main_for(factory: Callable[..., Node]) -> Callable[[], None]:
    """Return a console-script ``main`` for ``factory``."""
    def main() -> None:
        sys.exit(run_node(factory))
    return main
