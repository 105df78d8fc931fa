"""Presets and parameter validation: bad input gets a clear error naming what is wrong."""
import math

import pytest

from sma_control.core.units import GRAM_FORCE
from sma_hw.plant.params import WireParams
from sma_hw.plant.presets import DEFAULT_PRESET, preset, PRESETS


def test_names():
    assert PRESETS == ('paper_rig', 'flexinol_ht')
    assert DEFAULT_PRESET == 'paper_rig'
    assert preset() == preset('paper_rig')


def test_unknown_preset_lists_the_names():
    with pytest.raises(ValueError, match='paper_rig, flexinol_ht'):
        preset('paper')


def test_unknown_field_lists_the_fields():
    with pytest.raises(ValueError, match=r'heat_transfr.*known fields:.*heat_transfer'):
        preset('paper_rig', heat_transfr=100.0)


def test_override_is_applied_and_preset_unchanged():
    changed = preset('flexinol_ht', heat_transfer=80.0)
    assert changed.heat_transfer == 80.0
    assert preset('flexinol_ht').heat_transfer == 64.0


def test_flexinol_keeps_the_datasheet_constants():
    datasheet = WireParams()
    flexinol = preset('flexinol_ht')
    differing = [name for name, value in datasheet.as_dict().items()
                 if getattr(flexinol, name) != value]
    assert differing == []
    assert (flexinol.austenite_start, flexinol.austenite_finish,
            flexinol.martensite_start, flexinol.martensite_finish) == (88.0, 98.0, 72.0, 62.0)


def test_paper_rig_changes_only_stated_quantities():
    changed = {name for name, value in WireParams().as_dict().items()
               if getattr(preset('paper_rig'), name) != value}
    assert changed == {'heat_transfer', 'austenite_start', 'austenite_finish',
                       'martensite_start', 'martensite_finish'}


def test_paper_rig_geometry_and_rig():
    p = preset('paper_rig')
    assert p.diameter == pytest.approx(0.008 * 0.0254, rel=0.01)
    assert p.length == 0.18
    assert p.max_current == 0.4
    assert p.preload == pytest.approx(295 * GRAM_FORCE)
    assert p.load_cell_resolution == pytest.approx(2 * GRAM_FORCE)
    assert p.adc_bits == 12
    # about 5 ohm for 180 mm of 0.008 in wire (docs/simulated-wire.md)
    assert 4.0 < p.resistance(1.0) < p.resistance(0.0) < 6.0


@pytest.mark.parametrize('field, value, words', [
    ('diameter', -1.0, 'diameter must be > 0'),
    ('heat_transfer', 0.0, 'heat_transfer must be > 0'),
    ('max_current', math.nan, 'max_current must be finite'),
    ('noise_std', -0.1, 'noise_std must be >= 0'),
    ('adc_bits', 12.5, 'adc_bits must be an integer'),
    ('austenite_finish', 80.0, 'austenite_finish must be above austenite_start'),
    ('martensite_finish', 80.0, 'martensite_start must be above martensite_finish'),
    ('preload', 60.0, 'preload must be below load_cell_capacity'),
    ('ambient_temperature', 75.0, 'wire is not martensite at rest'),
    ('length', 'long', 'length must be a number'),
])
def test_invalid_values_are_refused(field, value, words):
    with pytest.raises(ValueError, match=words):
        preset('flexinol_ht', **{field: value})
