"""SRIV, least squares and the structure search on data from known transfer functions."""
import numpy as np
import pytest

from ident_data import output_error, prs
from sma_control.ident.sriv import Structure, least_squares, rt2, sriv, stabilise
from sma_control.ident.structure_search import format_table, search, structures

B1, A1 = 0.0284, -0.9656     # the paper's first-order model, eq. (6)


@pytest.fixture(scope='module')
def first_order():
    u = prs()
    return u, output_error([0.0, B1], [1.0, A1], u, noise=0.02, seed=0)


def test_sriv_recovers_paper_model_within_one_percent(first_order):
    u, y = first_order
    res = sriv(y, u, Structure(1, 1, 1))
    a1, b1 = res.theta
    assert res.converged
    assert abs(a1 - A1) < 0.01 * abs(A1)
    assert abs(b1 - B1) < 0.01 * abs(B1)
    # the reported standard errors are of the right size: the truth is within 4 se
    assert np.all(np.abs(res.theta - [A1, B1]) < 4 * res.std_errors)


def test_least_squares_is_biased_and_sriv_is_not(first_order):
    u, y = first_order
    ls = least_squares(y, u, Structure(1, 1, 1)).theta
    iv = sriv(y, u, Structure(1, 1, 1)).theta
    truth = np.array([A1, B1])
    assert abs(ls[1] - B1) > 0.05 * B1          # LS: b1 off by more than 5 %
    assert np.all(np.abs(iv - truth) < np.abs(ls - truth))


def test_rt2_is_on_the_simulated_output(first_order):
    u, y = first_order
    res = sriv(y, u, Structure(1, 1, 1))
    assert res.rt2 == pytest.approx(rt2(y[1:], res.model.simulate(u)[1:]))
    assert 0.95 < res.rt2 < 1.0
    assert res.yic < -10


def test_search_ranks_known_212_system_first():
    u = prs()
    # {2,1,2}: y = 0.05 z^-2 / (1 - 1.5 z^-1 + 0.6 z^-2) u
    y = output_error([0.0, 0.0, 0.05], [1.0, -1.5, 0.6], u, noise=0.01, seed=1)
    rows = search(y, u)
    assert len(rows) == 27
    top = [r.structure for r in rows[:2]]
    assert Structure(2, 1, 2) in top
    best = next(r for r in rows if r.structure == Structure(2, 1, 2)).result
    assert best.model.a[1:] == pytest.approx((-1.5, 0.6), abs=0.01)
    table = format_table(rows, top=10)
    assert table.splitlines()[0].split()[:6] == ['Rank', 'n', 'm', 'd', 'YIC', 'R_T^2']
    assert len(table.splitlines()) == 12


def test_structures_range_and_errors():
    assert len(structures()) == 27
    assert structures((1, 1, 1), (1, 1, 2)) == [Structure(1, 1, 1), Structure(1, 1, 2)]
    with pytest.raises(ValueError, match='exceeds'):
        structures((2, 1, 1), (1, 1, 1))
    with pytest.raises(ValueError):
        Structure(0, 1, 1)


def test_stabilise_reflects_roots():
    a = np.poly([2.0, 0.5])
    assert sorted(np.abs(np.roots(stabilise(a)))) == pytest.approx([0.5, 0.5])
