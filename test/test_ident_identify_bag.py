"""
``identify_bag``, identification's one entry point, called directly (no ROS, nothing written).

The executable's own behaviour is in test_identify_cli.py; here the result
itself: what it read, the kinds it compared, the parameters it stands for,
and the errors a script sees.
"""
import numpy as np
import pytest

from bag_factory import write_project_bag, write_signal_bag
from sma_control.core.controller_kinds import model_from_parameters
from sma_control.core.model import TvpModel
from sma_control.core.parameters import (config_from_parameters, load_params_file,
                                         validate_parameters)
from sma_control.ident import report
from sma_control.ident.align import AlignmentError
from sma_control.ident.bag_io import BagError
from sma_control.ident.data import DataError
from sma_control.ident.identify_bag import (IdentifyError, IdentifyOptions, identify_bag,
                                            validate_request)
from sma_control.ident.param_file import params_text


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_project_bag(tmp_path_factory.mktemp('bags') / 'rig', n=600)


@pytest.fixture(scope='module')
def tvp_result(bag):
    return identify_bag(str(bag), IdentifyOptions(model='tvp'))


def test_result_says_what_it_read_and_what_it_chose(bag, tvp_result):
    r = tvp_result
    assert r.samples == 600
    assert r.period == pytest.approx(0.05)
    assert r.comparison.chosen == 'tvp'
    assert list(r.comparison.results) == ['tvp']
    assert r.provenance['bag'] == str(bag)
    assert r.provenance['force_topic'] == '/force'
    assert r.provenance['current_topic'] == '/current'
    # the held-out validation is on the last quarter
    assert r.comparison.validation.held_out
    assert r.comparison.validation.samples == 150


def test_file_parameters_are_a_valid_controller_set(tvp_result):
    params = tvp_result.file_parameters([0.7, 0.75])
    assert params['poles'] == [0.7, 0.75]
    assert set(tvp_result.model_parameters()) <= set(params)
    assert 'poles' not in tvp_result.model_parameters()
    config = config_from_parameters(params)
    assert config.model.b1 == params['model.b1']
    assert validate_parameters({**params, 'current_limits': [0.0, 0.4]}) is None


@pytest.mark.parametrize('kind, order', [('tvp', 2), ('linear', 1)])
def test_the_parameter_file_holds_the_identified_model_exactly(bag, tvp_result, tmp_path,
                                                               kind, order):
    """Identified, written, loaded as the controller loads it: the same model, bit for bit."""
    r = tvp_result if kind == 'tvp' else identify_bag(str(bag), IdentifyOptions(model=kind))
    model = r.comparison.written.model.model
    assert isinstance(model, TvpModel) and len(model.a1) == order
    path = tmp_path / 'model.yaml'
    path.write_text(params_text(r.file_parameters([0.8, 0.8]), ['identified']))
    values = load_params_file(str(path))
    assert values['model.kind'] == 'tvp'
    assert TvpModel.from_parameters(values) == model
    assert model_from_parameters(values) == model
    assert config_from_parameters(values).model == model


def test_hysteresis_parameters_carry_the_laws_feedforward(bag):
    r = identify_bag(str(bag), IdentifyOptions(model='hysteresis'))
    assert r.comparison.chosen == 'hysteresis'
    assert r.model_parameters()['feedforward'] is True
    assert r.model_parameters()['model.kind'] == 'hysteresis'


def test_text_console_and_comments_describe_the_same_model(tvp_result):
    console = '\n'.join(report.console_lines(tvp_result))
    comments = report.identify_comments(tvp_result, 'rig 3, wire B')
    assert comments[0] == 'rig 3, wire B'
    assert 'writing model = tvp (as requested)' in console
    assert any(line.startswith('validation: R_T^2 = ') for line in comments)
    model_line = next(line for line in comments if line.startswith('model: TVP'))
    # the a1 coefficients the console prints are the ones the comments state
    assert model_line.split('a1(chi) = ')[1].split(',')[0] in console
    text = params_text(tvp_result.file_parameters([0.8, 0.8]), comments)
    assert text.startswith('# rig 3, wire B\n')


def test_summary_is_json_ready_and_names_every_kind(bag):
    r = identify_bag(str(bag), IdentifyOptions(model='auto'))
    data = report.summary(r)
    assert set(data['models']) == {'tvp', 'linear', 'hysteresis'}
    assert data['written_model'] == r.comparison.chosen
    assert data['samples'] == 600 and data["rate_hz"] == pytest.approx(20.0)


@pytest.mark.parametrize('options, message', [
    (IdentifyOptions(model='quadratic'), 'model must be one of'),
    (IdentifyOptions(part='half'), 'part must be one of'),
    (IdentifyOptions(timing_tolerance=0.7), 'timing_tolerance must be in'),
])
def test_bad_options_refused_before_reading(options, message):
    assert message in validate_request('/nonexistent', options)
    with pytest.raises(IdentifyError, match=message):
        identify_bag('/nonexistent', options)


def test_validation_bag_must_be_another_recording(bag):
    with pytest.raises(IdentifyError, match='validation_bag is the bag itself'):
        identify_bag(str(bag), IdentifyOptions(validation_bag=str(bag)))


def test_errors_of_the_bag_itself_keep_their_type(tmp_path):
    with pytest.raises(BagError, match='bag not found'):
        identify_bag(str(tmp_path / 'none'))
    stamps = np.arange(300, dtype=np.int64) * 50_000_000
    stamps[100:] += 25_000_000          # one period half again as long
    stamps[200:] += 300_000_000
    jumpy = write_project_bag(tmp_path / 'jumpy', n=300, stamps=stamps + 10**18)
    with pytest.raises(AlignmentError):
        identify_bag(str(jumpy), IdentifyOptions(timing_tolerance=0.05))


def test_validation_bag_at_another_rate_is_refused(bag, tmp_path):
    rng = np.random.default_rng(1)
    current = rng.uniform(0.0, 0.3, 400)
    force = 1.0 + 5.0 * current + 0.01 * rng.standard_normal(400)
    other = write_signal_bag(tmp_path / 'fast', force, current, period_ns=10_000_000)
    with pytest.raises(IdentifyError, match='validation_bag .* is sampled at 100 Hz'):
        identify_bag(str(bag), IdentifyOptions(model='linear', validation_bag=str(other)))


@pytest.fixture(scope='module')
def wire_1_bag(tmp_path_factory):
    """Record a wire whose linear first-order fit has b1 < 0 (docs/hysteresis-control.md)."""
    from sma_loop.wire_trial import random_wire, record
    rec = record(random_wire(7), seed=0)     # wire_7: its linear fit has b1 < 0
    force, current = rec.main_part()
    return write_signal_bag(tmp_path_factory.mktemp('wire') / 'wire_1', force, current)


def test_a_model_the_controller_would_refuse_is_not_written(wire_1_bag):
    with pytest.raises(DataError, match=r'the identified linear model cannot run the '
                                        r'controller: kI = .* \(b1 must be > 0'):
        identify_bag(str(wire_1_bag), IdentifyOptions(model='linear'))


def test_auto_writes_the_best_kind_the_controller_accepts(wire_1_bag):
    r = identify_bag(str(wire_1_bag), IdentifyOptions(model='auto'))
    comp = r.comparison
    assert comp.results['linear'].refused and 'b1 must be > 0' in comp.results['linear'].refused
    assert comp.chosen != 'linear' and comp.written.refused is None
    console = '\n'.join(report.console_lines(r))
    assert 'linear: the controller would refuse it: kI' in console
    assert 'best validation R_T^2 the controller accepts' in console
    assert report.summary(r)['models']['linear']['refused'] == comp.results['linear'].refused
