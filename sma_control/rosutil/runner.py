"""
One way to run a node: init, spin, clean shutdown on SIGINT and SIGTERM.

Every executable's ``main`` is ``main_for(SomeNode)``: ``-h``/``--help``
prints the module's help and exits before ROS starts (``rosutil.cli``); a
node that cannot start ends the process with ``[<executable>] error: ...``
and exit status 2.  A node may define ``on_shutdown()``; it is called before
the node is destroyed whatever ended the spin (signal, exception, external
shutdown), which is where the hardware and the simulator write 0 A.  A node
that sets ``exit_requested`` (e.g. a lifecycle node finalized by its
``shutdown`` transition) ends the process after its pending replies went out,
with the node's ``exit_code`` if it has one (``play`` sets 1 on a bag that
cannot be read to its end).

The executor: rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in
Python on every wake-up, a few hundred microseconds a sample on this
project's machine; rclpy's C++ ``EventsExecutor`` does not (figures in
docs/benchmarks.md).  The nodes on the per-sample path (``controller``,
``sim_plant``, ``hardware``: ``main_for(..., executor=PER_SAMPLE_EXECUTOR)``)
still spin the SingleThreadedExecutor: with the events executor the 1 kHz
soak lost 6 % of its force samples in a CI run here (docs/reliability.md),
and an executor is kept only if it holds every test.  The environment
variable ``SMA_EXECUTOR`` (``single`` or ``events``) chooses for any node.

The one-shot tools (``identify``, ``tune``) run once and exit with a status
that says who refused: ``main_once_for(SomeNode, errors)`` builds the node
(a ``OneShotNode``: its validated parameters and ``run()``), calls ``run()``
and maps the outcome to 0 (done), 1 (one of ``errors``: the data, a file or
a peer refused), 2 (invalid parameters) or 130 (interrupted; nothing
written), each error as one line.
"""
import os
import re
import signal
import sys
import time
from typing import Callable, List, Optional, Sequence, Type, Union

import rclpy
import rclpy.logging
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sma_control.rosutil import cli
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.params import (create_node, node_options, ParameterSet, ParamSpec,
                                        refuse_unknown_parameters, Validator)

#: seconds between checks for SIGINT/SIGTERM while idle
SIGNAL_LATENCY = 0.05
#: seconds a node that asked to exit keeps spinning, so its last replies are delivered
EXIT_LINGER = 0.3
#: exit status of a one-shot tool stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
EXIT_INTERRUPTED = 130
#: the executors a node can spin, by the names ``main_for`` and ``SMA_EXECUTOR`` take
EXECUTORS = {'single': SingleThreadedExecutor, 'events': EventsExecutor}
#: environment variable that overrides every node's executor (``EXECUTORS``)
EXECUTOR_ENV = 'SMA_EXECUTOR'
#: the executor of the nodes that answer every sample (controller, sim_plant, hardware)
PER_SAMPLE_EXECUTOR = 'single'


#: rcl's logger: on bad arguments it logs 'Failed to parse global arguments' itself
RCL_LOGGER = 'rcl'


def init_ros(argv: List[str], **kwargs) -> None:
    """
    ``rclpy.init``; bad ROS arguments (``-p x``, a broken params file): ConfigurationError.

    rcl logs an ERROR line of its own for bad arguments before it raises;
    the reason is in the exception, printed as the one documented line, so
    rcl's logger is held at FATAL during ``init`` (then put back, unless the
    arguments set it: ``--log-level rcl:=debug``).
    rclpy raises its ``RCLError``, which it does not export; it is a
    ``RuntimeError`` (``test_rclpy_api.py`` checks that it stays one).
    """
    before = rclpy.logging.get_logger_level(RCL_LOGGER)
    rclpy.logging.set_logger_level(RCL_LOGGER, rclpy.logging.LoggingSeverity.FATAL)
    try:
        rclpy.init(args=argv, **kwargs)
    except RuntimeError as exc:
        raise ConfigurationError(f'invalid ROS arguments: {rcl_message(exc)}') from None
    finally:
        if rclpy.logging.get_logger_level(RCL_LOGGER) == rclpy.logging.LoggingSeverity.FATAL:
            rclpy.logging.set_logger_level(RCL_LOGGER, before)


def rcl_message(exc: Exception) -> str:
    """Return an rcl error text without its C source locations (``, at /src/x.c:12``)."""
    return re.sub(r',? at \S+\.c:\d+', '', str(exc)).strip()


def executor_name(default: str = 'single') -> str:
    """Return the executor to spin: ``SMA_EXECUTOR`` if set, else ``default``."""
    name = os.environ.get(EXECUTOR_ENV, '') or default
    if name not in EXECUTORS:
        raise ConfigurationError(f'{EXECUTOR_ENV} must be one of {", ".join(EXECUTORS)}, '
                                 f'not {name!r}')
    return name


def run_node(factory: Callable[..., Union[Node, Sequence[Node]]],
             args: Optional[List[str]] = None, executor: str = 'single') -> int:
    """
    Create the node (or nodes) from ``factory`` and spin until shutdown; return an exit code.

    ``executor`` names the executor (``EXECUTORS``) unless ``SMA_EXECUTOR`` is set.
    """
    argv = sys.argv if args is None else args
    try:
        executor_class = EXECUTORS[executor_name(executor)]
        init_ros(argv, signal_handler_options=SignalHandlerOptions.NO)
    except ConfigurationError as exc:
        cli.print_error(str(exc), cli.executable_name(argv))
        return 2
    nodes: List[Node] = []
    code = 0
    stop = []

    def _stop(signum, _frame):
        stop.append(signum)

    def _exit_requested() -> bool:
        return all(getattr(n, 'exit_requested', False) for n in nodes)

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        made = create_node(factory)
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        spinner: Executor = executor_class()
        for node in nodes:
            refuse_unknown_parameters(node)   # done already by a node's last ParameterSet
            spinner.add_node(node)
        # spin_once with a short timeout so that a signal is acted on within
        # SIGNAL_LATENCY even when no callback is due.
        while not stop and rclpy.ok() and not _exit_requested():
            spinner.spin_once(timeout_sec=SIGNAL_LATENCY)
        if _exit_requested() and rclpy.ok():
            end = time.monotonic() + EXIT_LINGER
            while time.monotonic() < end:
                spinner.spin_once(timeout_sec=SIGNAL_LATENCY)
            code = max((getattr(n, 'exit_code', 0) for n in nodes), default=0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigurationError as exc:
        cli.print_error(str(exc), cli.executable_name(argv))
        code = 2
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        for node in nodes:
            hook = getattr(node, 'on_shutdown', None)
            if callable(hook):
                hook()
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def main_for(factory: Callable[..., Node], executor: str = 'single') -> Callable[[], None]:
    """
    Return a console-script ``main`` for ``factory``, spun by ``executor`` (``EXECUTORS``).

    The factory's module must define ``PURPOSE`` and ``SPECS`` (``rosutil.cli``):
    they are its ``--help``.
    """
    if executor not in EXECUTORS:
        raise ValueError(f'unknown executor {executor!r}')
    module = sys.modules[factory.__module__]
    cli.module_convention(module)   # a missing PURPOSE/SPECS fails at import, in the tests

    def main() -> None:
        cli.exit_on_help(module.__name__)
        sys.exit(run_node(factory, executor=executor))
    return main


class OneShotNode(Node):
    """
    A tool that runs once: its options are validated parameters, ``run()`` does the work.

    A node (not a script) so that its options are ROS parameters like every
    other executable's and it can reach other nodes' services (``apply_to``).
    """

    def __init__(self, name: str, specs: Sequence[ParamSpec], validate: Validator) -> None:
        super().__init__(name, **node_options())
        self.params = ParameterSet(self, specs, validate, lambda _values: None)

    def run(self) -> int:
        """Do the work; return the exit status or raise one of the tool's errors."""
        raise NotImplementedError


def run_once(factory: Callable[..., Node], errors: Sequence[Type[BaseException]],
             args: Optional[List[str]] = None) -> int:
    """
    Create the node, return ``node.run()``'s status; map failures to 1, 2 or 130.

    ``errors`` are the exceptions that mean the work was refused (exit 1);
    a ``ConfigurationError`` means invalid parameters (exit 2).  Either is
    printed as ``[<executable>] error: <reason>``.
    """
    argv = sys.argv if args is None else args
    name = cli.executable_name(argv)
    node = None
    try:
        init_ros(argv)
        node = create_node(factory)
        return node.run()
    except ConfigurationError as exc:
        cli.print_error(str(exc), name)
        return 2
    except tuple(errors) as exc:
        cli.print_error(str(exc), name)
        return 1
    except KeyboardInterrupt:
        cli.print_error('interrupted: nothing written', name)
        return EXIT_INTERRUPTED
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main_once_for(factory: Callable[..., Node],
                  errors: Sequence[Type[BaseException]]) -> Callable[[], None]:
    """Return a console-script ``main`` for a one-shot tool (``run_once``), as ``main_for``."""
    module = sys.modules[factory.__module__]
    cli.module_convention(module)

    def main() -> None:
        cli.exit_on_help(module.__name__)
        sys.exit(run_once(factory, errors))
    return main
