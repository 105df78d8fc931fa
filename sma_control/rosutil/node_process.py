"""
Start installed executables the way ``ros2 run sma_control <exe>`` does.

``ros2 run`` finds the package prefix through the ament index and executes
``<prefix>/lib/sma_control/<exe>``; ``NodeProcess`` does the same in a
subprocess, so tests and benchmarks exercise exactly what a user runs.
``RosTestNode`` is the caller's own rclpy node (in a private context) with
helpers to wait for messages.  Shared by ``test/`` and ``bench/``, which is
why it is installed with the package rather than kept beside the tests.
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


def executable_path(name: str, package: str = 'sma_control') -> str:
    """Return ``<prefix>/lib/<package>/<name>`` as ``ros2 run`` resolves it."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an installed executable (colcon build?)')
    return path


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
