"""The simulated wire behaves like the paper's rig: steady states, hysteresis, response."""
import math

import pytest

from sma_control.core.units import GRAM_FORCE
from sma_hw.plant.presets import preset, PRESETS
from sma_hw.plant.wire import SmaWire

DT = 0.05
PRELOAD = 295 * GRAM_FORCE
FULL = 1200 * GRAM_FORCE


def hold(wire: SmaWire, current: float, seconds: float = 60.0) -> float:
    """Hold a current until steady; return the true tension."""
    for _ in range(int(seconds / DT)):
        wire.step(current, DT)
    return wire.tension


def mean_reading(wire: SmaWire, current: float, samples: int = 100) -> float:
    """Average load-cell reading while the current keeps being applied."""
    total = 0.0
    for _ in range(samples):
        wire.step(current, DT)
        total += wire.measure()
    return total / samples


def time_constant(wire: SmaWire, current: float, limit: float = 120.0) -> float:
    """63 % time of the tension after stepping to ``current`` from the present steady state."""
    start = wire.tension
    trace = [hold(wire, current, DT) for _ in range(int(limit / DT))]
    target = start + 0.632 * (trace[-1] - start)
    return next(k + 1 for k, f in enumerate(trace) if f >= target) * DT


@pytest.mark.parametrize('name', PRESETS)
def test_preload_at_zero_current(name):
    wire = SmaWire(preset(name))
    assert mean_reading(wire, 0.0) == pytest.approx(PRELOAD, rel=0.03)
    # and it comes back after a full heating cycle
    hold(wire, 0.4)
    hold(wire, 0.0)
    assert mean_reading(wire, 0.0) == pytest.approx(PRELOAD, rel=0.03)


@pytest.mark.parametrize('name', PRESETS)
def test_full_current_gives_about_1200_gf(name):
    wire = SmaWire(preset(name))
    hold(wire, 0.4)
    assert mean_reading(wire, 0.4) == pytest.approx(FULL, rel=0.10)


@pytest.mark.parametrize('name', PRESETS)
def test_steady_force_grows_with_current(name):
    wire = SmaWire(preset(name))
    forces = [hold(wire, 0.025 * k) for k in range(17)]
    assert all(b >= a for a, b in zip(forces, forces[1:])), forces
    moving = [f for f in forces if f > forces[0] + 0.05]
    assert len(moving) >= 2
    # once the wire transforms, every further 25 mA adds tension
    assert all(b > a + 0.02 for a, b in zip(moving, moving[1:])), moving


@pytest.mark.parametrize('name, current', [('paper_rig', 0.2), ('flexinol_ht', 0.35)])
def test_heating_and_cooling_branches_differ(name, current):
    params = preset(name)
    from_below = SmaWire(params, seed=1)
    hold(from_below, current)
    from_above = SmaWire(params, seed=1)
    hold(from_above, 0.4)
    hold(from_above, current)
    gap = mean_reading(from_above, current) - mean_reading(from_below, current)
    # the cooling branch keeps more austenite, hence more tension
    assert gap > params.load_cell_resolution


def test_minor_loop_starts_from_the_fraction_reached():
    # Heat part-way into the transformation, then cool: on the flexinol_ht
    # wire (26 K of hysteresis) a small cooling leaves the martensite fraction
    # where it was; a larger one re-forms martensite on a new branch started
    # from that fraction, never jumping to the major cooling curve.
    wire = SmaWire(preset('flexinol_ht'))
    hold(wire, 0.38)
    xi, tension, temperature = wire.martensite, wire.tension, wire.temperature
    assert 0.05 < xi < 0.95
    hold(wire, 0.36)
    assert wire.temperature < temperature - 5.0
    assert wire.martensite == pytest.approx(xi, abs=1e-9)
    assert wire.tension == pytest.approx(tension, abs=1e-9)
    previous = wire.tension
    for _ in range(int(60 / DT)):
        wire.step(0.3, DT)
        assert abs(wire.tension - previous) < 0.2   # continuous through the reversal
        previous = wire.tension
    assert xi < wire.martensite < 1.0
    assert wire.tension > preset('flexinol_ht').preload + 0.5


def test_paper_rig_time_constant_mid_range():
    wire = SmaWire(preset('paper_rig'))
    hold(wire, 0.25)
    tau = time_constant(wire, 0.35)
    assert 0.8 <= tau <= 3.0, tau


def test_flexinol_is_slow():
    # the datasheet wire: 63 % rise times of several seconds (reference 5.5-10 s,
    # docs/simulated-wire.md)
    wire = SmaWire(preset('flexinol_ht'))
    hold(wire, 0.3)
    assert time_constant(wire, 0.4) > 4.0


def test_heat_balance_outside_the_transformation():
    # below A_s nothing transforms: T = T_amb + I^2 R / (h pi d L) exactly
    params = preset('flexinol_ht')
    wire = SmaWire(params)
    hold(wire, 0.2, 120.0)
    assert wire.martensite == 1.0
    expected = params.ambient_temperature + 0.2 ** 2 * params.resistance(1.0) / (
        params.heat_transfer * math.pi * params.diameter * params.length)
    assert wire.temperature == pytest.approx(expected, abs=1e-3)


def test_latent_heat_slows_the_transformation():
    fast = SmaWire(preset('paper_rig', latent_heat=0.0))
    slow = SmaWire(preset('paper_rig'))
    for wire in (fast, slow):
        hold(wire, 0.3, 1.0)
    assert slow.tension < fast.tension - 0.05


@pytest.mark.parametrize('name', PRESETS)
@pytest.mark.parametrize('command', [float('nan'), -1.0, -math.inf, math.inf, 1e9, 0.41, '2'])
def test_current_never_exceeds_the_limit(name, command):
    params = preset(name)
    wire = SmaWire(params)
    for _ in range(200):
        wire.step(command, DT)
        assert 0.0 <= wire.current <= params.max_current
    reference = SmaWire(params)
    for _ in range(200):
        reference.step(min(max(float(command), 0.0), 0.4) if command == command else 0.0, DT)
    assert wire.tension == reference.tension


def test_lower_max_current_is_obeyed():
    wire = SmaWire(preset('paper_rig', max_current=0.25))
    wire.step(0.4, DT)
    assert wire.current == 0.25


def test_bad_dt_is_refused():
    wire = SmaWire(preset('paper_rig'))
    for dt in (-0.05, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='dt'):
            wire.step(0.1, dt)
    assert wire.time == 0.0 and wire.current == 0.0
