"""
``ros2 param load`` of every shipped law file into a running controller of either kind.

ros2cli 0.32's ``ros2 param load --use-wildcard NODE FILE`` is rclpy's
``AsyncParameterClient.load_parameter_file``: one ``SetParameters`` request with
the file's entries in file order, which rclpy's parameter service sets one at a
time.  Both that and one ``set_parameters`` call per entry are reproduced here
against a real controller.  Each load ends in exactly the file's law or changes
nothing, and between two entries the parameters are never a mix of two files.
"""
import glob
import os
from typing import Any, Dict, List

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from rclpy.parameter import parameter_dict_from_yaml_file
from rclpy.parameter_client import AsyncParameterClient

from ros_services import call, ParamClient, TIMEOUT
from sma_control.core.parameters import law_entries, load_params_file
from sma_control.nodes.controller_node import SPECS
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from rcl_interfaces.srv import SetParameters

pytestmark = pytest.mark.ros

CONFIG = os.path.join(get_package_share_directory('sma_control'), 'config')
FILES = sorted(os.path.basename(p) for p in glob.glob(os.path.join(CONFIG, '*.yaml')))
STARTS = {'tvp': 'paper_tvp.yaml', 'hysteresis': 'sim_hysteresis.yaml'}
NAMES = [s.name for s in SPECS]


def ros2_param_load(ros: RosTestNode, path: str) -> List[Any]:
    """Do what ``ros2 param load --use-wildcard /controller PATH`` does; return the results."""
    client = AsyncParameterClient(ros.node, '/controller')
    assert client.wait_for_services(timeout_sec=TIMEOUT)
    future = client.load_parameter_file(path, use_wildcard=True)
    assert ros.spin_until(future.done, TIMEOUT), 'set_parameters did not answer'
    return list(future.result().results)


def one_call_per_entry(ros: RosTestNode, path: str, params: ParamClient, before: Dict,
                       after: Dict) -> List[Any]:
    """Set the file's entries one ``set_parameters`` call each; check every state between."""
    client = ros.node.create_client(SetParameters, '/controller/set_parameters')
    results = []
    for msg in parameter_dict_from_yaml_file(path, use_wildcard=True).values():
        reply = call(ros, client, SetParameters.Request(parameters=[msg]))
        results += reply.results
        now = params.get(NAMES)
        assert now in (before, after), \
            f'after {msg.name}: a mix of two files: ' + \
            f'{ {n: v for n, v in now.items() if v != before[n]} }'
    ros.node.destroy_client(client)
    return results


def expected(before: Dict[str, Any], path: str) -> Dict[str, Any]:
    """Return the controller's parameters once the file at ``path`` is applied whole."""
    return {**before, **load_params_file(path)}


@pytest.mark.parametrize('start', sorted(STARTS))
def test_every_shipped_file_loads_whole_into_either_kind(start):
    start_file = os.path.join(CONFIG, STARTS[start])
    with RosTestNode() as ros, NodeProcess('controller',
                                           ros_args=['--params-file', start_file]) as proc:
        params = ParamClient(ros, '/controller')
        assert params.ready()
        initial = params.get(NAMES)
        assert initial['model.kind'] == start
        for name in FILES:
            path = os.path.join(CONFIG, name)
            state = params.get(NAMES)
            results = ros2_param_load(ros, path)
            assert all(r.successful for r in results), (name, [r.reason for r in results])
            assert params.get(NAMES) == expected(state, path), name
            kind = load_params_file(path)['model.kind']
            assert f'applied the {kind} law file' in proc.output()
            # and back, one set_parameters call per entry, never a mix on the way
            results = one_call_per_entry(ros, start_file, params, expected(state, path),
                                         expected(expected(state, path), start_file))
            assert all(r.successful for r in results), (name, [r.reason for r in results])
            assert params.get(NAMES) == expected(expected(state, path), start_file)


def test_a_refused_file_changes_nothing_and_says_why(tmp_path):
    with open(os.path.join(CONFIG, 'sim_hysteresis.yaml')) as f:
        doc = yaml.safe_load(f)
    doc['/**']['ros__parameters']['poles'] = [0.7, 1.5]
    bad = tmp_path / 'bad_hysteresis.yaml'
    bad.write_text(yaml.safe_dump(doc, sort_keys=False))
    start_file = os.path.join(CONFIG, 'paper_tvp.yaml')
    with RosTestNode() as ros, NodeProcess('controller',
                                           ros_args=['--params-file', start_file]) as proc:
        params = ParamClient(ros, '/controller')
        assert params.ready()
        before = params.get(NAMES)
        results = one_call_per_entry(ros, str(bad), params, before, before)
        assert params.get(NAMES) == before
        refused = [r for r in results if not r.successful]
        assert len(refused) == 1 and 'hysteresis law file' in refused[0].reason \
            and 'nothing changed' in refused[0].reason and 'poles' in refused[0].reason
        assert results[-1] is refused[0]
        assert 'held since model.kind' not in proc.output()


def test_a_lone_kind_then_other_entries_is_dropped_whole():
    start_file = os.path.join(CONFIG, 'paper_tvp.yaml')
    with RosTestNode() as ros, NodeProcess('controller',
                                           ros_args=['--params-file', start_file]) as proc:
        params = ParamClient(ros, '/controller')
        assert params.ready()
        before = params.get(NAMES)
        assert params.set_one('model.kind', 'hysteresis').successful
        assert params.set_one('poles', [0.6, 0.6]).successful     # held
        assert params.get(NAMES) == before
        assert params.set_one('poles', [0.5, 0.5]).successful     # a repeat: dropped, applied
        assert params.get(NAMES) == {**before, 'poles': [0.5, 0.5]}
        out = proc.output()
        assert 'holding it and the entries that follow' in out
        assert 'dropped, nothing of it applied: poles came a second time' in out


def test_law_entries_cover_every_shipped_file():
    for name in FILES:
        values = load_params_file(os.path.join(CONFIG, name))
        assert list(values)[0] == 'model.kind', name
        assert set(law_entries(values['model.kind'])) <= set(values), name
