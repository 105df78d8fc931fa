"""The timing convention and the refusal of data that cannot be put on a grid."""
import numpy as np
import pytest

from sma_control.ident.align import AlignmentError, align, check_stamps

MS = 1_000_000


def _grid(n=10, period=50 * MS, t0=1_000 * MS):
    return t0 + period * np.arange(n, dtype=np.int64)


def test_current_logged_after_sample_k_is_u_k():
    t = _grid(5)
    force = np.arange(5.0)
    # command k logged 1 ms after stamp k; value 10 + k
    res = align(t, force, t + MS, 10.0 + np.arange(5))
    assert list(res.current) == [10, 11, 12, 13, 14]
    assert res.period == pytest.approx(0.05)
    assert res.held == 0 and res.dropped == 0
    assert list(res.t) == pytest.approx([0, 0.05, 0.1, 0.15, 0.2])


def test_last_message_in_interval_wins_and_previous_holds():
    t = _grid(4)
    log = np.array([t[0] + MS, t[0] + 2 * MS, t[2] + MS])     # two in [t0,t1), none in [t1,t2)
    res = align(t, np.zeros(4) + np.arange(4), log, np.array([1.0, 2.0, 3.0]))
    assert list(res.current) == [2.0, 2.0, 3.0, 3.0]
    assert res.held == 2
    assert any('held' in n for n in res.notes)


def test_message_at_exactly_the_next_stamp_belongs_to_the_next_interval():
    t = _grid(3)
    res = align(t, np.arange(3.0), np.array([t[0], t[1]]), np.array([1.0, 2.0]))
    assert list(res.current) == [1.0, 2.0, 2.0]


def test_leading_samples_without_current_are_dropped():
    t = _grid(6)
    res = align(t, np.arange(6.0), np.array([t[2] + MS]), np.array([0.3]))
    assert res.dropped == 2 and len(res.force) == 4 and res.force[0] == 2.0


@pytest.mark.parametrize('stamps, message', [
    ([0, 50, 50, 100], 'duplicated force stamps'),
    ([0, 50, 40, 100], 'go backwards'),
    ([0, 50, 100, 250, 300, 350], 'gaps in the force samples'),
    ([0, 50, 80, 150, 200, 250], 'irregular sampling'),
    ([0], 'only 1 force sample'),
])
def test_bad_timing_refused(stamps, message):
    with pytest.raises(AlignmentError, match=message):
        check_stamps(np.array(stamps, np.int64) * MS)


def test_small_jitter_accepted():
    t = _grid(100) + np.random.default_rng(0).integers(-5 * MS, 5 * MS, 100)
    assert check_stamps(np.sort(t)) == pytest.approx(0.05, rel=0.05)


def test_currents_on_another_clock_refused():
    t = _grid(10)
    with pytest.raises(AlignmentError, match='different clocks'):
        align(t, np.arange(10.0), t + 10 ** 15, np.ones(10))
