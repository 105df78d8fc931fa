"""config/sim_{tvp,linear}.yaml: written by identify, valid, true to the plant."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sma_control.core.controller import GainScheduledPI, validate_config
from sma_control.core.gains import pole_placement_gains
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_hw.plant.presets import preset
from sma_hw.plant.wire import SmaWire

REPO = Path(__file__).resolve().parents[1]
FILES = ('sim_tvp', 'sim_linear')


def config(name: str, directory: Path = REPO / 'config'):
    """Return the ControllerConfig a params file gives the controller."""
    return config_from_parameters(load_params_file(directory / f'{name}.yaml'))


def plant_steady_force(current: float) -> float:
    wire = SmaWire(preset('paper_rig'))
    for _ in range(1200):
        wire.step(current, 0.05)
    return wire.tension


@pytest.mark.parametrize('name', FILES)
def test_file_is_a_valid_controller_configuration(name):
    assert validate_config(config(name)) is None


def test_model_forms():
    linear, tvp = config('sim_linear').model, config('sim_tvp').model
    assert len(linear.a1) == 1 and linear.units.input == 'current'
    assert linear.units.current_scale == pytest.approx(0.4)
    assert len(tvp.a1) >= 2 and tvp.a1[1] != 0.0
    assert tvp.units.input in ('current', 'current_squared')
    for model in (linear, tvp):
        assert model.units.force_offset == pytest.approx(preset('paper_rig').preload, abs=0.05)


@pytest.mark.parametrize('name', FILES)
def test_gains_positive_across_the_range(name):
    cfg = config(name)
    model = cfg.model
    forces = np.linspace(model.units.force_offset, 12.0, 50)
    kp, ki = pole_placement_gains(model.a1_of_y(model.units.force_to_y(forces)), model.b1,
                                  cfg.poles)
    assert np.all(kp > 0) and ki > 0


def model_steady_force(name: str, current: float) -> float:
    """Run a params file's model at a constant current until steady; return its force [N]."""
    model = config(name).model
    return float(model.simulate(np.full(3000, current))[-1])


@pytest.mark.parametrize('current', [0.2, 0.3, 0.4])
def test_tvp_steady_state_matches_the_plant(current):
    # The TVP model carries the static nonlinearity (I^2 and the sqrt(y) term);
    # the fixed linear model cannot, which is the point of scheduling.  The
    # fit data mix the heating and the cooling branch, hence 15 %.
    plant = plant_steady_force(current)
    tvp = model_steady_force('sim_tvp', current)
    linear = model_steady_force('sim_linear', current)
    assert tvp == pytest.approx(plant, rel=0.15)
    assert abs(tvp - plant) < abs(linear - plant)


@pytest.mark.parametrize('name', FILES)
def test_step_on_the_simulator_settles(name):
    # pure-python loop (core + plant), the way sim_plant + controller run it
    pi = GainScheduledPI(config(name))
    wire = SmaWire(preset('paper_rig'), seed=2)
    forces = []
    for k in range(20 * 40):
        force = wire.measure()
        step = pi.step(force, 4.0 if k < 400 else 8.0)
        assert 0.0 <= step.command <= 0.4
        wire.step(step.command, 0.05)
        forces.append(force)
    after = np.array(forces[400:])
    assert np.all(np.abs(after[-200:] - 8.0) < 0.02 * 8.0)    # within 2 % after 20 s


def identified_from_excite(a1_order: int):
    """Run identify's core on excite's default sequence through the paper_rig plant, seed 0."""
    from sma_control.ident.excitation import PrsDesign
    from sma_control.ident.pipeline import identify, Options
    from sma_hw.plant.characterize import run_open_loop, SAMPLE_TIME

    current = PrsDesign().sequence()          # excite's defaults
    force = run_open_loop(preset('paper_rig'), current, seed=0)
    return identify(force, current, SAMPLE_TIME, Options(a1_order=a1_order))


def test_shipped_files_are_what_identify_computes_on_the_simulator():
    # tools/regenerate_sim_models.sh records excite on sim_plant (seed 0,
    # lockstep) and runs identify; the same data through identify's core
    # must give the shipped numbers.
    for name in FILES:
        assert 'written by sma_control identify' in (REPO / 'config' / f'{name}.yaml').read_text()
    ident = identified_from_excite(a1_order=2)
    tvp, linear = config('sim_tvp').model, config('sim_linear').model
    assert ident.chosen == tvp.units.input == 'current_squared'
    assert tvp.a1 == pytest.approx(ident.fit.tvp.a1, rel=1e-6)
    assert tvp.b1 == pytest.approx(ident.fit.tvp.b1, rel=1e-6)
    assert ident.fit.tvp_statically_sound
    first_order = ident.fits['current'].linear.model
    assert linear.a1 == pytest.approx((first_order.a[1],), rel=1e-6)
    assert linear.b1 == pytest.approx(first_order.b[0], rel=1e-6)
    for model in (tvp, linear):
        assert model.units.force_scale == pytest.approx(ident.fit.units.force_scale, rel=1e-9)


def test_first_order_tvp_of_this_simulator_is_flagged_unsound_at_full_current():
    # why the shipped TVP file has a1 of order 2: order 1 (the paper's form)
    # has no steady state near 0.4 A on this plant, and identify says so.
    ident = identified_from_excite(a1_order=1)
    assert not ident.fit.tvp_statically_sound
    assert ident.fit.tvp_steady_input_limit < 1.0
    assert 'no steady state' in ident.static_warning()
    assert identified_from_excite(a1_order=2).static_warning() is None


def test_independent_fit_script_runs_and_writes_loadable_files(tmp_path):
    spec = importlib.util.spec_from_file_location('fit_sim_models',
                                                  REPO / 'bench' / 'fit_sim_models.py')
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(['--out', str(tmp_path)]) == 0
    for name in FILES:
        assert validate_config(config(name, tmp_path)) is None


def test_a_non_finite_tvp_model_is_called_unusable():
    import dataclasses
    import math

    from sma_control.ident.pipeline import _steady_limit
    ident = identified_from_excite(a1_order=1)
    broken = dataclasses.replace(ident.fit.tvp, b1=float('nan'), a1=(-0.95, -0.02))
    fit = dataclasses.replace(ident.fit, tvp=broken,
                              tvp_steady_input_limit=_steady_limit(broken, ident.fit.y))
    assert fit.tvp_steady_input_limit == -math.inf and not fit.tvp_statically_sound
    ident.fits[ident.chosen] = fit
    assert 'is not finite' in ident.static_warning()
