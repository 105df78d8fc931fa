"""
The in-process closed loop (``sma_loop.engine``): the nodes' timing, the same trace as DDS.

The DDS comparison runs the real node classes in lockstep over DDS
(``sma_loop.lockstep``, the demo's default) and the engine with the same
seed, trajectory and controller file: every row must agree to 1e-9.
"""
import math
import re

import numpy as np
import pytest

from sma_control.core.parameters import read_controller_file
from sma_control.core.controller import GainScheduledPI
from sma_control.trajectories import Waveform
from sma_loop.engine import LoopController, ModelPlant, Plant, run_loop, WirePlant
from sma_loop.model_files import model_file

from hysteresis_models import wire_model  # noqa: I100 - test helper

STEPS = Waveform('steps', levels=(5.0, 8.0, 6.0), period=3.0)


def shipped(preset: str = 'paper_rig') -> dict:
    """Return the shipped gain-scheduled controller parameters for ``preset``."""
    return read_controller_file(model_file('tvp', preset, {'tvp_file': ''}))


@pytest.mark.ros
@pytest.mark.parametrize('preset,seed', [('paper_rig', 1), ('flexinol_ht', 2)])
def test_one_run_gives_the_trace_of_the_lockstep_nodes_over_dds(preset, seed):
    from sma_loop.lockstep import LoopSetup, run_closed_loop   # ROS: only this test needs it
    params = shipped(preset)
    dds = run_closed_loop(LoopSetup(preset, params, STEPS, 10.0, seed=seed))
    engine = run_loop(LoopController.from_parameters(params), WirePlant(preset, seed),
                      STEPS, 10.0)
    assert engine.completed and engine.samples == 201
    trace = engine.trace
    assert len(trace) == len(dds) == 199               # 0.1 s .. 10 s: the first reference
    assert np.array_equal(trace.time, dds.time)
    assert np.array_equal(trace.reference, dds.reference)
    assert set(trace.reference) == {5.0, 8.0, 6.0}
    assert np.ptp(trace.force) > 1.0                   # the wire moved
    assert np.max(np.abs(trace.force - dds.force)) <= 1e-9
    assert np.max(np.abs(trace.current - dds.current)) <= 1e-9


class ProbePlant(Plant):
    """A plant that records every call and returns a force that rises with each sample."""

    def start(self) -> None:
        self.calls = []

    def sample(self, t: float) -> float:
        self.calls.append(('sample', t))
        return 4.0 + 0.01 * len(self.calls)

    def apply(self, current: float, t: float) -> float:
        self.calls.append(('apply', t, current))
        return current


def test_the_engine_keeps_the_nodes_timing():
    params = shipped()
    plant = ProbePlant()
    w = Waveform('steps', levels=(5.0, 7.0), period=1.0)
    result = run_loop(LoopController.from_parameters(params), plant, w, 2.0)
    calls = plant.calls
    # sample k at k * 50 ms, its command applied at the same instant, 41 samples to 2 s
    assert len(calls) == 2 * 41 and result.samples == 41
    for k in range(41):
        assert calls[2 * k][0] == 'sample' and calls[2 * k][1] == pytest.approx(k * 0.05)
        assert calls[2 * k + 1][:2] == ('apply', calls[2 * k][1])
    # no reference for samples 0 and 1 (the reference node's first tick is at 50 ms and
    # reaches the controller with sample 2): 0 A, and those rows are not in the trace
    assert [c[2] for c in calls[1:4:2]] == [0.0, 0.0]
    trace = result.trace
    assert trace.time[0] == pytest.approx(0.1) and len(trace) == 39
    # the level of trajectory time 1 s: ticked at 1.05 s, used from the sample at 1.1 s
    assert trace.reference[np.flatnonzero(trace.time < 1.099)].max() == 5.0
    assert trace.reference[np.flatnonzero(trace.time > 1.099)].min() == 7.0
    # the commands are the node's core, fed the same samples
    core = GainScheduledPI(LoopController.from_parameters(params).config)
    expected = [core.step(f, r).command for f, r in zip(trace.force, trace.reference)]
    assert np.array_equal(trace.current, expected)
    assert [c[2] for c in calls[5::2]] == expected


def test_the_reference_is_clamped_to_reference_limits_as_the_node_clamps_it():
    params = dict(shipped(), reference_limits=[0.0, 6.0])
    result = run_loop(LoopController.from_parameters(params), WirePlant(),
                      Waveform('constant', offset=8.0), 1.0)
    assert set(result.trace.reference) == {6.0}


def test_same_seed_same_trace_another_seed_another():
    loop = LoopController.from_parameters(shipped())

    def force(seed):
        return run_loop(loop, WirePlant('paper_rig', seed), STEPS, 4.0).trace.force

    assert np.array_equal(force(3), force(3))
    assert not np.array_equal(force(3), force(4))


def test_the_files_own_model_as_the_plant_tracks_a_step_without_error():
    params = shipped()
    loop = LoopController.from_parameters(params)
    plant = ModelPlant(loop.config.model)
    result = run_loop(loop, plant, Waveform('step', offset=5.0, amplitude=3.0, period=10.0),
                      30.0)
    assert result.completed
    trace = result.trace
    assert trace.force[0] == pytest.approx(params['model.force_offset'])   # the model's rest
    assert abs(trace.force[-1] - 8.0) < 1e-3                 # no noise, an integrator
    assert trace.current.max() <= 0.4 and trace.current.min() >= 0.0


def test_a_hysteresis_file_runs_on_its_own_model_and_on_the_wire():
    model = wire_model()
    loop = LoopController.from_parameters(dict(model.to_parameters(), feedforward=True))
    step = Waveform('step', offset=5.0, amplitude=3.0, period=20.0)
    result = run_loop(loop, ModelPlant(model), step, 40.0)
    assert result.completed and abs(result.trace.force[-1] - 8.0) < 1e-3
    wire = run_loop(loop, WirePlant('flexinol_ht', 0), step, 40.0)
    assert wire.completed and wire.control_faults == 0
    assert np.all((wire.trace.current >= 0.0) & (wire.trace.current <= 0.4))


def test_a_diverging_model_stops_the_run_with_its_reason():
    params = shipped()
    loop = LoopController.from_parameters(params)
    runaway = dict(params, **{'model.a1': [-1.2]})   # open loop y[k+1] = 1.2 y[k] + b1 u
    plant = ModelPlant(LoopController.from_parameters(runaway).config.model)
    result = run_loop(loop, plant, Waveform('constant', offset=6.0), 60.0)
    assert not result.completed
    assert 'overload' in result.failure
    assert result.samples < 1200
    assert all(math.isfinite(c) and 0.0 <= c <= 0.4 for c in result.trace.current)


@pytest.mark.parametrize('change,reason', [
    ({'poles': [1.2, 0.5]}, 'poles must each lie in (0, 1)'),
    ({'reference_limits': [5.0, 2.0]}, 'reference_limits must be two finite numbers [min, max]'),
])
def test_an_invalid_controller_is_refused_with_the_reason(change, reason):
    with pytest.raises(ValueError, match=re.escape(reason)):
        LoopController.from_parameters(dict(shipped(), **change))
