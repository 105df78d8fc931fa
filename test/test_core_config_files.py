"""config/paper_*.yaml: loadable, valid, and sensible gains over the rig's force range."""
import os

import numpy as np
import pytest

from sma_control.core.controller import validate_config
from sma_control.core.gains import pole_placement_gains
from sma_control.core.parameters import (DEFAULTS, NODE_DEFAULTS, config_from_parameters,
                                         load_params_file)
from sma_control.core.units import GRAM_FORCE

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config')
FORCES = np.linspace(2.9, 11.8, 90)   # preload .. about 1200 gf


@pytest.mark.parametrize('name', ['paper_tvp.yaml', 'paper_linear.yaml'])
def test_paper_config_is_valid_with_positive_gains_over_the_force_range(name):
    values = load_params_file(os.path.join(CONFIG, name))
    assert set(values) <= set(DEFAULTS) | set(NODE_DEFAULTS)
    config = config_from_parameters(values)
    assert validate_config(config) is None
    model = config.model
    kp, ki = pole_placement_gains(model.a1_of_y(model.units.force_to_y(FORCES)), model.b1,
                                  config.poles)
    assert np.all(kp > 0) and ki > 0


def test_paper_tvp_is_the_papers_model_and_interpretation():
    config = config_from_parameters(load_params_file(os.path.join(CONFIG, 'paper_tvp.yaml')))
    m = config.model
    assert (m.b1, m.a1, m.units.input) == (1.64e-4, (-0.9665, -3e-4), 'current_squared')
    assert m.units.force_offset == pytest.approx(2.893, abs=1e-3)   # 295 gf preload removed
    assert m.units.y_to_force(1.0) - m.units.y_to_force(0.0) == pytest.approx(GRAM_FORCE)
    # its steady state covers the rig's range inside 0..0.4 A
    assert 0.3 < m.steady_state_current(11.8) < 0.4


def test_paper_linear_is_normalised_as_eqs_1_2():
    config = config_from_parameters(load_params_file(os.path.join(CONFIG, 'paper_linear.yaml')))
    m = config.model
    assert (m.b1, m.a1, m.units.input) == (0.0284, (-0.9656,), 'current')
    assert m.units.force_to_y(1200 * GRAM_FORCE) == pytest.approx(1.0)
    assert m.units.force_to_y(295 * GRAM_FORCE) == pytest.approx(0.0)
    assert m.units.current_to_u(0.4) == pytest.approx(1.0)


def test_node_defaults_are_the_paper_tvp_file():
    values = load_params_file(os.path.join(CONFIG, 'paper_tvp.yaml'))
    for name, value in values.items():
        default = {**DEFAULTS, **NODE_DEFAULTS}[name]
        assert value == pytest.approx(default) if not isinstance(value, str) else value == default


def test_params_file_wildcard_and_errors(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    poles: [0.7, 0.7]\n'
                    '/controller:\n  ros__parameters:\n    model:\n      b1: 2.0\n')
    assert load_params_file(path) == {'poles': [0.7, 0.7], 'model.b1': 2.0}
    path.write_text('/**/controller:\n  ros__parameters:\n    poles: [0.6, 0.6]\n'
                    '/left/controller:\n  ros__parameters:\n    poles: [0.7, 0.7]\n')
    assert load_params_file(path, namespace='/left') == {'poles': [0.7, 0.7]}
    assert load_params_file(path) == {'poles': [0.6, 0.6]}
    path.write_text('other_node:\n  ros__parameters:\n    x: 1\n'
                    'controller:\n  ros__parameters:\n    x: 2\n')
    with pytest.raises(ValueError, match="no 'ros__parameters' section for node /left/control"):
        load_params_file(path, namespace='left')
    path.write_text('- 1\n- 2\n')
    with pytest.raises(ValueError, match='not a ROS parameters file'):
        load_params_file(path)
