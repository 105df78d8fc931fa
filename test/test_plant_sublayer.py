"""
The sublayer physics family: Tanaka kinetics, branches that rejoin the major loop.

These hold ``sma_hw.plant.sublayer`` to what docs/simulated-wire.md says it
is, and to what makes it a different family from the cosine wire: a steeper
transformation (exponential, full slope at A_s), minor loops that rejoin the
major loop and return to their reversal point, the same heat balance, and
a deterministic sensor per seed.  A soft load path (1e3 N/m) runs soundly in
both families.
"""
import math

import numpy as np
import pytest

from sma_hw.plant.families import make_wire
from sma_hw.plant.presets import preset
from sma_hw.plant.sublayer import LN_100, SublayerWire
from sma_hw.plant.wire import SmaWire

DT = 0.05


def hold(wire: SmaWire, current: float, seconds: float = 40.0) -> float:
    """Hold a current until steady; return the true tension [N]."""
    for _ in range(int(round(seconds / DT))):
        wire.step(current, DT)
    return wire.tension


def test_major_loop_spans_the_rig_and_returns_to_the_preload():
    wire = SublayerWire(preset('sublayer_ht'))
    rest = hold(wire, 0.0, 10.0)
    currents = [0.3 + 0.01 * k for k in range(11)]
    heating = [hold(wire, i) for i in currents]
    cooling = [hold(wire, i) for i in reversed(currents)][::-1]
    assert all(b >= a - 1e-9 for a, b in zip(heating, heating[1:])), heating
    assert heating[-1] - rest > 8.0                      # about 1200 gf at 0.4 A
    gaps = [c - h for h, c in zip(heating, cooling)]
    assert min(gaps) >= -1e-6 and max(gaps) > 3.0        # cooling branch above heating
    assert hold(wire, 0.0, 60.0) == pytest.approx(rest, abs=0.02)


def test_a_minor_loop_rejoins_the_major_loop_and_returns_to_its_reversal_point():
    params = preset('sublayer_ht')
    major = SublayerWire(params)
    hold(major, 0.4, 60.0)
    major_at_030 = hold(major, 0.30)
    wire = SublayerWire(params)
    reversal = hold(wire, 0.36, 60.0)                    # mid-transformation
    assert hold(wire, 0.34) == pytest.approx(reversal, abs=1e-6)   # flat after the turn
    assert hold(wire, 0.30) == pytest.approx(major_at_030, abs=0.01)  # back on the major loop
    assert hold(wire, 0.36, 60.0) == pytest.approx(reversal, abs=0.01)  # return point
    # the cosine family's scaled branch does neither: that is how the families differ
    cosine = SmaWire(preset('flexinol_ht'))
    cos_major = SmaWire(preset('flexinol_ht'))
    hold(cos_major, 0.4, 60.0)
    cos_major_at_030 = hold(cos_major, 0.30)
    cos_reversal = hold(cosine, 0.36, 60.0)
    assert abs(hold(cosine, 0.30) - cos_major_at_030) > 0.3
    assert abs(hold(cosine, 0.36, 60.0) - cos_reversal) > 0.1


def test_the_transformation_is_steeper_than_the_cosine_familys():
    params = preset('sublayer_ht')
    sub, cos = SublayerWire(params), SmaWire(params)
    temps = np.linspace(params.austenite_start - 2.0, params.austenite_finish + 2.0, 4001)

    def steepest(curve):
        values = np.array([curve(t) for t in temps])
        return float(np.max(-np.diff(values) / np.diff(temps)))
    ratio = steepest(sub._austenite_left) / steepest(cos._austenite_left)
    assert ratio == pytest.approx(LN_100 / (math.pi / 2.0), rel=0.01)     # 2.93
    # full slope at A_s, where the cosine starts flat
    just_above = params.austenite_start + 0.05
    assert 1.0 - sub._austenite_left(just_above) > 20 * (1.0 - cos._austenite_left(just_above))
    # 1 % left at A_f, as Tanaka's constants are chosen
    assert sub._austenite_left(params.austenite_finish) == pytest.approx(0.01)
    assert sub._martensite_made(params.martensite_finish) == pytest.approx(0.99)


def test_the_heat_balance_holds_through_the_transformation():
    # electrical energy in = heat stored + heat lost + latent heat absorbed (per metre)
    params = preset('sublayer_ht')
    wire = SublayerWire(params)
    capacity = params.density * params.area * params.specific_heat
    loss = params.heat_transfer * math.pi * params.diameter
    latent = params.density * params.area * params.latent_heat
    dt, current = 0.0125, 0.4                  # one substep per step: power frozen as inside
    t0, xi0 = wire.temperature, wire.martensite
    energy_in = lost = 0.0
    for _ in range(int(12.0 / dt)):
        before = wire.temperature
        energy_in += current ** 2 * params.resistance(wire.martensite) / params.length * dt
        wire.step(current, dt)
        lost += loss * 0.5 * (before + wire.temperature - 2 * params.ambient_temperature) * dt
    assert xi0 - wire.martensite > 0.1                     # it transformed
    absorbed = latent * (xi0 - wire.martensite)
    stored = capacity * (wire.temperature - t0) + absorbed
    # the latent term is large enough for the balance to see it missing
    assert absorbed > 5 * 0.002 * energy_in
    assert stored + lost == pytest.approx(energy_in, rel=0.002)


def test_the_same_seed_gives_the_same_readings_and_another_seed_others():
    params = preset('sublayer_ht')
    currents = np.random.default_rng(0).uniform(0.0, 0.4, 400)

    def readings(seed):
        wire = SublayerWire(params, seed=seed)
        out = []
        for i in currents:
            wire.step(i, DT)
            out.append(wire.measure())
        return out
    assert readings(3) == readings(3)
    assert readings(3) != readings(4)


@pytest.mark.parametrize('physics', ['cosine', 'sublayer'])
def test_a_soft_load_path_runs_soundly(physics):
    # a 1e3 N/m bias spring: the force can only rise by k eps_L L (7.2 N at 0.18 m)
    params = preset('bias_spring' if physics == 'sublayer' else 'flexinol_ht',
                    series_stiffness=1.0e3, preload=3.0, heat_transfer=70.0)
    top = params.preload + params.series_stiffness * params.transformation_strain * params.length
    wire = make_wire(physics, params)
    currents = np.random.default_rng(1).choice([0.0, 0.3, 0.35, 0.37, 0.4], 600)
    for i in currents:
        for _ in range(5):
            wire.step(i, DT)
            assert math.isfinite(wire.tension) and math.isfinite(wire.temperature)
            assert 0.0 <= wire.martensite <= 1.0
            assert params.preload - 1e-6 <= wire.tension <= top + 1e-6
    heating = [hold(wire.__class__(params), i) for i in (0.3, 0.4)]
    assert heating[1] - heating[0] > 5.0                    # it transforms within 0.4 A
