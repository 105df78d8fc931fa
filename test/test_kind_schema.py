"""The controller kinds' schemas are the one source: node, registry, defaults, state, files."""
from dataclasses import dataclass, fields
import math
import subprocess
import sys

import pytest

from sma_control.core.controller import ControllerConfig, GainScheduledPI, TVP
from sma_control.core.controller_kinds import KINDS, REGISTRY
from sma_control.core.hysteresis_control import HYSTERESIS
from sma_control.core.kind_schema import ControlLaw, ModelMemory, option_rows, SampleTimed
from sma_control.core.model import TvpModel
from sma_control.core.pi_control import PI
from sma_control.core.parameters import (controller_rows, ControllerParameters, DEFAULTS,
                                         law_entries, NODE_DEFAULTS, parse, ParamsFileError,
                                         read_controller_file, validate_parameters)
from sma_control.core.supervisor import (InputSupervisor, STATE_FIELDS, STATE_LABEL,
                                         STATE_TABLE, StateRow, SupervisorConfig)

CONTROL_LAW = [name for name in dir(ControlLaw) if not name.startswith('_')]
MODEL_MEMORY = ['idle', 'model_status', 'sample_time']


def test_the_registry_is_the_kinds_schemas():
    assert REGISTRY == {'tvp': TVP, 'hysteresis': HYSTERESIS, 'pi': PI}
    assert KINDS == ('tvp', 'hysteresis', 'pi')
    for kind in REGISTRY.values():
        assert kind.entries[0] == 'model.kind'
        assert kind.options == tuple(r.name for r in kind.option_rows)
        assert kind.required == tuple(r.name for r in kind.model_rows if r.required)
    assert HYSTERESIS.options == ('feedforward_pole', 'reference_lead', 'lead_step',
                                  'slope_floor', 'tracking_poles', 'tracking_rate')
    assert TVP.options == () and TVP.required == ()
    assert PI.entries == ('model.kind',) and PI.options == ('kp', 'ki', 'model.sample_time')


@pytest.mark.parametrize('kind', list(REGISTRY.values()), ids=list(REGISTRY))
def test_an_option_default_is_its_config_field(kind):
    defaults = {f.name: f.default for f in fields(kind.config)}
    for row in kind.option_rows:
        expected = defaults[row.name.rsplit('.', 1)[-1]]    # model.sample_time: sample_time
        assert row.default == (list(expected) if isinstance(expected, tuple) else expected)
        assert DEFAULTS[row.name] == row.default


def test_option_rows_take_the_default_from_the_dataclass():
    @dataclass(frozen=True)
    class Config:
        gain: float = 0.25
        poles: tuple = (0.5, 0.6)

    rows = option_rows(Config, {'gain': dict(meaning='a gain', unit='A/N'),
                                'poles': dict(meaning='poles', element_type=float)})
    assert [(r.name, r.default, r.type_name, r.unit) for r in rows] == [
        ('gain', 0.25, 'double', 'A/N'), ('poles', [0.5, 0.6], 'double[]', '')]


def test_the_node_declares_exactly_the_rows():
    from sma_control.nodes import controller_node
    rows = controller_rows()
    assert [s.name for s in controller_node.SPECS] == [r.name for r in rows]
    for spec, row in zip(controller_node.SPECS, rows):
        assert (spec.default, spec.unit, spec.value_range) == (row.default, row.unit,
                                                               row.value_range)
        assert spec.read_only == (row.name == 'max_current')
    names = [r.name for r in rows]
    assert len(names) == len(set(names))
    assert set(names) == set(DEFAULTS) | set(NODE_DEFAULTS)


def test_a_name_two_kinds_share_says_each_meaning():
    by_name = {r.name: r for r in controller_rows()}
    text = by_name['model.force_offset'].meaning
    assert text.startswith('tvp: force at model output y = 0') and \
        'hysteresis: force with every relay off (w0)' in text
    assert by_name['model.kind'].constraints == 'tvp | hysteresis | pi'
    assert by_name['tracking_rate'].meaning.startswith('hysteresis: ')
    assert by_name['poles'].meaning.startswith('tvp, hysteresis: closed-loop pole')  # not pi's
    assert by_name['current_limits'].meaning == '[min, max] of current_command'  # every kind's
    sample_time = by_name['model.sample_time'].meaning
    assert sample_time.startswith('hysteresis: sampling time')
    assert '; pi: force sample' in sample_time


def test_law_entries_are_the_kinds_rows():
    assert law_entries('hysteresis') == (HYSTERESIS.entries + ('poles', 'feedforward')
                                         + HYSTERESIS.options)
    assert law_entries('tvp') == TVP.entries + ('poles', 'feedforward')
    assert law_entries('pi') == ('model.kind', 'feedforward', 'kp', 'ki', 'model.sample_time')


def test_parse_gives_the_configuration_or_the_reason():
    parsed = parse({})
    assert isinstance(parsed, ControllerParameters)
    assert parsed.law == ControllerConfig(TvpModel.from_parameters(DEFAULTS))
    assert parsed.limits == SupervisorConfig() and parsed.max_current == 0.4
    reason = parse({'poles': [0.8, 1.2]})
    assert isinstance(reason, str) and 'poles' in reason
    assert validate_parameters({'poles': [0.8, 1.2]}) == reason
    assert validate_parameters({}) is None
    unset = parse({'model.kind': 'hysteresis'})
    assert unset.startswith('model.kind is hysteresis but model.sample_time, model.tau')


def test_every_law_is_a_control_law_and_only_a_memory_law_has_a_memory():
    assert set(CONTROL_LAW) == {'command', 'config', 'last_error', 'last_reference',
                                'reconfigure', 'reset', 'resume', 'step'}
    for kind in REGISTRY.values():
        assert all(hasattr(kind.law, name) for name in CONTROL_LAW), kind.name
    # the tvp law carries no placeholder members
    assert not any(hasattr(GainScheduledPI, name) for name in MODEL_MEMORY)
    assert all(hasattr(HYSTERESIS.law, name) for name in MODEL_MEMORY)
    law = GainScheduledPI(parse({}).law)
    assert not isinstance(law, ModelMemory) and not isinstance(law, SampleTimed)
    pi = PI.law(parse({'model.kind': 'pi', 'kp': 0.01, 'model.sample_time': 0.05}).law)
    assert isinstance(pi, SampleTimed) and not isinstance(pi, ModelMemory)


def test_a_tvp_supervisor_reports_its_kind_without_a_memory():
    parsed = parse({})
    sup = InputSupervisor(parsed.law, parsed.limits)
    sup.reference(6.0)
    row = sup.force_sample(5.0, 1.0)
    assert isinstance(row, StateRow) and row.command == row[STATE_FIELDS.index('command')]
    assert math.isnan(row.theta) and math.isnan(row.model_force)
    assert sup.status().values['model kind'] == 'tvp'


def test_the_state_row_is_named_by_the_table():
    assert StateRow._fields == STATE_FIELDS == tuple(f.name for f in STATE_TABLE)
    assert STATE_LABEL.split(',') == list(STATE_FIELDS)
    own = {name for kind in REGISTRY.values() for name in kind.state_fields}
    assert own == {f.name for f in STATE_TABLE if not f.filled}
    assert STATE_FIELDS[-1] == 'hunting'     # a new field comes last: a layout keeps its own


def test_the_one_reader_refuses_what_the_node_refuses(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('controller:\n  ros__parameters:\n    pols: [0.5, 0.5]\n')
    with pytest.raises(ParamsFileError, match=r"c.yaml: \['pols'\] are not controller"):
        read_controller_file(str(path))
    path.write_text('controller:\n  ros__parameters:\n    poles: [0.5, 1.5]\n')
    assert read_controller_file(str(path)) == {'poles': [0.5, 1.5]}
    with pytest.raises(ParamsFileError, match="fails the controller's validation: poles"):
        read_controller_file(str(path), check=True)
    with pytest.raises(ParamsFileError, match='cannot read controller parameters'):
        read_controller_file(str(tmp_path / 'none.yaml'))


def test_tune_reads_its_defaults_without_the_node_module():
    code = ('import sys, sma_loop.tune_cli; '
            "print('sma_control.nodes.controller_node' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == 'False'
