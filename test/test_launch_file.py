"""The launch file parses and starts the three nodes (full ROS 2 installs only)."""
import importlib.util
import os

import pytest

LAUNCH_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'launch', 'sim_closed_loop.launch.py')


def test_launch_file_is_valid_python():
    with open(LAUNCH_FILE) as f:
        compile(f.read(), LAUNCH_FILE, 'exec')


def test_launch_file_describes_plant_controller_and_reference():
    # launch / launch_ros are not on the package index: this test runs where
    # ROS 2 is installed natively and is skipped (saying so) elsewhere.
    actions = pytest.importorskip(
        'launch_ros.actions', reason='launch_ros is not installed (not on the package index)')
    spec = importlib.util.spec_from_file_location('sim_closed_loop', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    nodes = [e for e in description.entities if isinstance(e, actions.Node)]
    assert len(nodes) == 3
