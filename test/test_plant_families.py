"""Physics families: the law a (physics, preset) pair builds, and the errors a wrong pair gets."""
import pytest

from sma_hw.backends import SimulatedRig
from sma_hw.plant import families
from sma_hw.plant.families import (default_preset, family_of, family_params, FAMILIES,
                                   make_wire, resolve_preset)
from sma_hw.plant.presets import preset, PRESETS, SUBLAYER_PRESETS
from sma_hw.plant.sublayer import SublayerWire
from sma_hw.plant.wire import SmaWire
from sma_loop.engine import WirePlant


def test_families_and_their_presets():
    assert FAMILIES == ('cosine', 'sublayer')
    assert families.FAMILY_PRESETS == {'cosine': PRESETS, 'sublayer': SUBLAYER_PRESETS}
    assert default_preset('cosine') == 'paper_rig' and default_preset('sublayer') == 'sublayer_ht'
    assert [family_of(n) for n in PRESETS + SUBLAYER_PRESETS] == ['cosine'] * 2 + ['sublayer'] * 2
    # every preset name belongs to one family only
    assert not set(PRESETS) & set(SUBLAYER_PRESETS)


def test_the_cosine_family_is_the_wire_it_always_was():
    wire = make_wire('cosine', preset('paper_rig'), seed=3)
    assert type(wire) is SmaWire
    assert type(make_wire('sublayer', preset('sublayer_ht'))) is SublayerWire
    assert SimulatedRig(preset('paper_rig')).physics == 'cosine'
    assert WirePlant('flexinol_ht').physics == 'cosine'
    assert WirePlant('bias_spring').physics == 'sublayer'


def test_a_preset_of_the_family_or_its_default():
    assert resolve_preset('cosine', '') == 'paper_rig'
    assert resolve_preset('sublayer', 'bias_spring') == 'bias_spring'
    assert (family_params('sublayer', heat_transfer=70.0)
            == preset('sublayer_ht', heat_transfer=70.0))


@pytest.mark.parametrize('call, text', [
    (lambda: make_wire('brinson', preset()), "unknown physics 'brinson'; choose one of: "
                                             'cosine, sublayer'),
    (lambda: resolve_preset('sublayer', 'paper_rig'),
     "unknown plant preset 'paper_rig'; choose one of: sublayer_ht, bias_spring (it is a "
     'cosine preset: -p physics:=cosine)'),
    (lambda: resolve_preset('cosine', 'nope'),
     "unknown plant preset 'nope'; choose one of: paper_rig, flexinol_ht"),
    (lambda: family_of('nope'), "unknown plant preset 'nope'; choose one of: paper_rig, "
                                'flexinol_ht, sublayer_ht, bias_spring'),
    (lambda: SimulatedRig(preset(), physics='x'), "unknown physics 'x'"),
])
def test_a_wrong_pair_is_refused_naming_the_choices(call, text):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value).startswith(text)
