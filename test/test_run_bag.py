"""
A run of the in-process engine as a bag: the messages the nodes would publish, readable by all.

The encoders against rosbags' own serializer; a short loop's bag read back
by rosbags' ``Reader`` and by identify's ``read_bag``: every sample of the
trace is in it with the same force, command and current, and the state
rows carry their field names.
"""
import numpy as np
from rosbags.rosbag2 import Reader

from sma_control.core.parameters import read_controller_file
from sma_control.core.supervisor import STATE_FIELDS, STATE_LABEL
from sma_control.ident.bag_io import read_bag, typestore
from sma_control.trajectories import Waveform
from sma_loop.engine import LoopController, run_loop, WirePlant
from sma_loop.model_files import model_file
from sma_loop.run_bag import RunBag, StateEncoder, WrenchEncoder


def test_the_encoders_give_what_rosbags_serializes():
    ts = typestore()
    for stamp, force in ((0, 0.0), (1_234_567_890_123, 6.25), (50_000_000, -1e-3)):
        msg = ts.deserialize_cdr(WrenchEncoder().encode(stamp, force),
                                 'geometry_msgs/msg/WrenchStamped')
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == stamp
        assert msg.header.frame_id == 'sma_wire'
        assert msg.wrench.force.z == force
        assert (msg.wrench.force.x, msg.wrench.torque.z) == (0.0, 0.0)
    row = [float(k) + 0.5 for k in range(len(STATE_FIELDS))]
    row[3] = float('nan')
    msg = ts.deserialize_cdr(StateEncoder().encode(row), 'std_msgs/msg/Float64MultiArray')
    assert msg.layout.dim[0].label == STATE_LABEL
    assert msg.layout.dim[0].label.split(',') == list(STATE_FIELDS)
    assert np.array_equal(msg.data, row, equal_nan=True)


def test_an_engine_run_as_a_bag_holds_every_sample_of_its_trace(tmp_path):
    params = read_controller_file(model_file('tvp', 'paper_rig', {}))
    loop = LoopController.from_parameters(params)
    bag = RunBag(str(tmp_path / 'run'))
    step = Waveform(kind='step', offset=4.0, amplitude=2.0, period=5.0)
    result = run_loop(loop, WirePlant('paper_rig', 0), step, 12.0, bag=bag)
    bag.close()
    trace = result.trace
    ts = typestore()
    with Reader(tmp_path / 'run') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        state = [ts.deserialize_cdr(raw, 'std_msgs/msg/Float64MultiArray')
                 for _, _, raw in reader.messages(
                     connections=[c for c in reader.connections
                                  if c.topic == '/controller/state'])]
    assert counts['/force'] == result.samples
    assert counts['/current'] == counts['/current_command'] == counts['/controller/state']
    assert counts['/reference'] > 0
    rows = np.array([m.data for m in state])
    used = rows[~np.isnan(rows[:, STATE_FIELDS.index('reference')])]
    assert np.array_equal(used[:, STATE_FIELDS.index('stamp')], trace.time)
    assert np.array_equal(used[:, STATE_FIELDS.index('force')], trace.force)
    assert np.array_equal(used[:, STATE_FIELDS.index('command')], trace.current)
    series = read_bag(str(tmp_path / 'run'))          # an identification bag too
    assert len(series.force.value) == result.samples
    stamps = series.force.stamp_ns * 1e-9
    picked = np.searchsorted(stamps, trace.time - 1e-9)
    assert np.allclose(stamps[picked], trace.time, atol=1e-9)
    assert np.array_equal(series.force.value[picked], trace.force)
