"""Pole placement with the lambda convention (sma_control.core.gains)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sma_control.core.controller import ControllerConfig, GainScheduledPI
from sma_control.core.gains import (closed_loop_matrix, kp_warning, pole_placement_gains,
                                    validate_design, validate_poles)
from sma_control.core.model import TvpModel

pole = st.floats(min_value=0.02, max_value=0.98)
a1s = st.floats(min_value=-0.999, max_value=0.999)
b1s = st.floats(min_value=1e-4, max_value=10.0)


def test_worked_number_of_control_law_md():
    # paper TVP model at y = 400: chi = 20, a1 = -0.9725
    model = TvpModel(b1=1.64e-4, a1=(-0.9665, -3e-4))
    kp, ki = pole_placement_gains(model.a1_of_y(400.0), model.b1, (0.8, 0.8))
    assert kp == pytest.approx(2027.4, abs=0.05)
    assert ki == pytest.approx(243.9, abs=0.05)


def test_sign_convention_gives_poles_at_plus_lambda_not_minus():
    kp, ki = pole_placement_gains(-0.9725, 1.64e-4, (0.8, 0.8))
    eig = np.linalg.eigvals(closed_loop_matrix(-0.9725, 1.64e-4, kp, ki))
    assert np.allclose(eig, [0.8, 0.8], atol=1e-6)   # not -0.8: no oscillating loop


@settings(max_examples=60, deadline=None)
@given(a1=a1s, b1=b1s, l1=pole, l2=pole)
def test_closed_loop_matrix_eigenvalues_are_the_requested_poles(a1, b1, l1, l2):
    kp, ki = pole_placement_gains(a1, b1, (l1, l2))
    char = np.poly(closed_loop_matrix(a1, b1, kp, ki))
    # compare characteristic polynomials: robust even for (near-)double poles
    assert np.allclose(char, np.poly([l1, l2]), atol=1e-9)
    # and the paper's eq. (12) written out
    assert np.allclose(char, [1.0, a1 - 1 + b1 * kp + b1 * ki, -(a1 + b1 * kp)], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(a1=a1s, b1=b1s, l1=pole, l2=pole)
def test_controller_on_frozen_plant_has_the_requested_poles(a1, b1, l1, l2):
    """Simulate the real controller on y+ = -a1 y + b1 u and fit its recurrence."""
    config = ControllerConfig(TvpModel(b1=b1, a1=(a1,)), poles=(l1, l2),
                              current_limits=(-1e12, 1e12))
    pi = GainScheduledPI(config)
    y, ys = 1.0, []
    for _ in range(12):
        ys.append(y)
        u = pi.step(force=y, reference=0.0).command
        y = -a1 * y + b1 * u
    ys = np.array(ys)
    # y[k+2] = alpha y[k+1] + beta y[k]  <=>  z^2 - alpha z - beta
    rows = np.column_stack([ys[1:-1], ys[:-2]])
    (alpha, beta), *_ = np.linalg.lstsq(rows, ys[2:], rcond=None)
    assert np.allclose([1.0, -alpha, -beta], np.poly([l1, l2]), atol=1e-6)


@pytest.mark.parametrize('poles', [(0.0, 0.8), (1.0, 0.8), (0.8, 1.2), (-0.8, -0.8),
                                   (float('nan'), 0.5), (0.8,), (0.5, 0.5, 0.5)])
def test_poles_outside_unit_interval_are_refused(poles):
    reason = validate_poles(poles)
    assert reason is not None and 'poles' in reason


def test_design_refusals_b1_zero_and_ki_not_positive():
    assert 'must not be 0' in validate_design(0.0, (0.8, 0.8))
    reason = validate_design(-1.64e-4, (0.8, 0.8))
    assert reason is not None and 'kI' in reason and '<= 0' in reason
    assert validate_design(1.64e-4, (0.8, 0.8)) is None


def test_kp_not_positive_is_a_warning_only():
    # a1 = -0.5 with poles 0.8, 0.8: lambda1*lambda2 = 0.64 >= 0.5 -> kp < 0
    assert validate_design(0.03, (0.8, 0.8)) is None
    warning = kp_warning([-0.5, -0.97], 0.03, (0.8, 0.8))
    assert warning is not None and 'kp <= 0' in warning and '1 of 2' in warning
    assert kp_warning([-0.97], 0.03, (0.8, 0.8)) is None
