"""
Start installed executables the way ``ros2 run sma_control <exe>`` does.

``ros2 run`` finds the package prefix through the ament index and executes
``<prefix>/lib/sma_control/<exe>``; ``NodeProcess`` does the same in a
subprocess, so tests and benchmarks exercise exactly what a user runs.
``RosTestNode`` is the caller's own rclpy node (in a private context) with
helpers to wait for messages.  Shared by ``test/`` and ``bench/``, which is
why it is installed with the package rather than kept beside the tests;
so are the counters of what a process used (``cpu_seconds``,
``cpu_wait_seconds``, ``rss_bytes``, read from ``/proc``).
"""
import os
import signal
import subprocess
import tempfile
import time
from typing import Callable, Dict, List, Optional

import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

_TICK = os.sysconf('SC_CLK_TCK')
_PAGE = os.sysconf('SC_PAGE_SIZE')


def executable_path(name: str, package: str = 'sma_control') -> str:
    """Return ``<prefix>/lib/<package>/<name>`` as ``ros2 run`` resolves it."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an installed executable (colcon build?)')
    return path


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, all its threads [s]."""
    with open(f'/proc/{pid}/stat') as f:
        text = f.read()
    # the command name may hold spaces: fields start after the closing parenthesis
    fields = text[text.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def cpu_wait_seconds(pid: int) -> float:
    """
    Time the threads of ``pid`` were runnable but waited for a CPU so far [s].

    The scheduler's run-queue delay (``/proc/<pid>/task/*/schedstat``, its
    second field): near 0 on a machine with CPUs to spare, and what a node
    loses to other jobs on a loaded one.  Threads that ended are not counted.
    """
    total = 0
    task_dir = f'/proc/{pid}/task'
    for tid in os.listdir(task_dir):
        try:
            with open(f'{task_dir}/{tid}/schedstat') as f:
                total += int(f.read().split()[1])
        except (OSError, IndexError, ValueError):
            continue                 # the thread ended meanwhile
    return total * 1e-9


def rss_bytes(pid: int) -> int:
    """Resident set size of process ``pid`` [bytes]."""
    with open(f'/proc/{pid}/statm') as f:
        return int(f.read().split()[1]) * _PAGE


class NodeProcess:
    """One installed executable in a subprocess, with ``--ros-args``."""

    def __init__(self, name: str, params: Optional[Dict[str, object]] = None,
                 ros_args: Optional[List[str]] = None, args: Optional[List[str]] = None,
                 env: Optional[Dict[str, str]] = None,
                 command: Optional[List[str]] = None) -> None:
        # ``command`` replaces the installed executable (e.g. a bench script run by python)
        self.name = name
        cmd = list(command or [executable_path(name)]) + list(args or [])
        ros = list(ros_args or [])
        for key, value in (params or {}).items():
            ros += ['-p', f'{key}:={_param_text(value)}']
        if ros:
            cmd += ['--ros-args'] + ros
        self.cmd = cmd
        self.log = tempfile.NamedTemporaryFile(
            mode='w+', prefix=f'{name}_', suffix='.log', delete=False)
        full_env = dict(os.environ)
        full_env['PYTHONUNBUFFERED'] = '1'
        full_env.update(env or {})
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT,
                                     env=full_env, start_new_session=True)

    def output(self) -> str:
        """Return everything the process printed so far."""
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc.poll() is None

    def signal(self, sig: int = signal.SIGTERM) -> None:
        """Send ``sig`` to the process."""
        if self.alive():
            self.proc.send_signal(sig)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL after ``timeout``; return the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        return self.proc.returncode

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return str(value)


class RosTestNode:
    """The test's own node in a private context, with wait helpers."""

    def __init__(self, name: str = 'sma_test') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``predicate()`` is true; False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def __enter__(self) -> 'RosTestNode':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
