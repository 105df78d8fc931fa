"""The simulated load cell: quantisation, range, noise, drift and determinism for a seed."""
import pytest

from sma_hw.plant.presets import preset, PRESETS
from sma_hw.plant.wire import SmaWire

DT = 0.05


def trace(wire: SmaWire, samples: int = 400):
    """Measured force under a current sweep."""
    out = []
    for k in range(samples):
        wire.step(0.4 * (k % 200) / 200, DT)
        out.append(wire.measure())
    return out


@pytest.mark.parametrize('name', PRESETS)
def test_same_seed_same_trace(name):
    assert trace(SmaWire(preset(name), seed=3)) == trace(SmaWire(preset(name), seed=3))


@pytest.mark.parametrize('name', PRESETS)
def test_different_seed_different_noise(name):
    a = trace(SmaWire(preset(name), seed=1))
    b = trace(SmaWire(preset(name), seed=2))
    assert sum(x != y for x, y in zip(a, b)) > len(a) // 4


def test_reset_restarts_the_seed_sequence():
    wire = SmaWire(preset('paper_rig'), seed=5)
    first = trace(wire)
    assert wire.temperature > 25.5
    wire.reset()
    assert (wire.temperature, wire.martensite, wire.current) == (25.0, 1.0, 0.0)
    assert trace(wire) == first


def test_readings_are_adc_codes_at_load_cell_resolution():
    params = preset('paper_rig')
    lsb = params.load_cell_capacity / 2 ** params.adc_bits
    readings = trace(SmaWire(params, seed=1))
    for value in readings:
        code = value / lsb
        assert code == pytest.approx(round(code), abs=1e-6)
    # 2 g resolution is coarser than one 12-bit code (1.2 g): neighbouring
    # distinct readings are at least one code apart, never closer
    distinct = sorted(set(readings))
    assert min(b - a for a, b in zip(distinct, distinct[1:])) >= lsb * 0.999


def test_noise_free_reading_is_within_one_quantum_of_the_tension():
    params = preset('paper_rig', noise_std=0.0)
    wire = SmaWire(params)
    quantum = params.load_cell_resolution / 2 + params.load_cell_capacity / 2 ** params.adc_bits
    for k in range(300):
        wire.step(0.3, DT)
        assert abs(wire.measure() - wire.tension) <= quantum


def test_noise_has_the_configured_spread():
    params = preset('paper_rig', noise_std=0.05)
    wire = SmaWire(params, seed=4)
    readings = [wire.measure() for _ in range(2000)]
    mean = sum(readings) / len(readings)
    std = (sum((r - mean) ** 2 for r in readings) / len(readings)) ** 0.5
    assert mean == pytest.approx(wire.tension, abs=0.01)
    assert std == pytest.approx(0.05, rel=0.15)


def test_drift_moves_the_reading_not_the_tension():
    wire = SmaWire(preset('paper_rig', noise_std=0.0, drift_rate=0.01))
    start = wire.measure()
    for _ in range(1200):       # 60 s at 0 A
        wire.step(0.0, DT)
    assert wire.measure() - start == pytest.approx(0.6, abs=0.03)
    assert wire.tension == pytest.approx(preset('paper_rig').preload)


def test_reading_saturates_at_the_adc_range():
    params = preset('paper_rig', noise_std=0.0, drift_rate=100.0)
    wire = SmaWire(params)
    wire.step(0.0, 10.0)
    full_scale = (2 ** params.adc_bits - 1) * params.load_cell_capacity / 2 ** params.adc_bits
    assert wire.measure() == pytest.approx(full_scale)
