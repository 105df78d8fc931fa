"""excite's start, driven directly: matching, holding 0 A until a current answers, giving up."""
import pytest

from sma_control.ident.excite_start import (ANSWER_TIMEOUT, Discovery, MATCH_TIMEOUT,
                                            StartGate)

ALL = Discovery(command_subscribed=True)
NOBODY = Discovery(command_subscribed=False, unmatched=('/force', '/current'),
                   current_matched=False)


def gate(start_timeout: float = 30.0) -> StartGate:
    return StartGate(0.0, start_timeout, '/force', '/current_command')


def test_it_holds_0_A_until_the_first_current_arrives_then_starts():
    g = gate()
    assert g.poll(0.1, NOBODY) is None and g.phase == 'matching'
    assert g.poll(0.2, ALL) is None and g.phase == 'holding' and not g.started
    assert [g.hold(), g.hold()] == [0.0, 0.0] and g.held == 2
    assert g.poll(0.3, ALL) is None and g.phase == 'holding'    # no answer yet
    g.on_current()
    assert g.poll(0.4, ALL) is None and g.started


def test_a_current_that_arrived_while_matching_skips_the_hold():
    g = gate()
    g.on_current()
    g.poll(0.1, ALL)
    assert g.started and g.held == 0


def test_no_answer_within_the_answer_timeout_starts_with_a_warning():
    g = gate()
    g.poll(1.0, ALL)
    g.hold()
    assert g.poll(1.0 + ANSWER_TIMEOUT - 0.01, ALL) is None and not g.started
    warning = g.poll(1.0 + ANSWER_TIMEOUT, ALL)
    assert g.started
    assert warning == (f'no current message answered the 0 A commands (1 sent) within '
                       f'{ANSWER_TIMEOUT:g} s: starting anyway; the first answers may be '
                       f'missing from the bag')


def test_unmatched_subscriptions_wait_for_the_match_timeout_then_go_on_with_a_warning():
    g = gate()
    late = Discovery(True, unmatched=('/current',), current_matched=False)
    assert g.poll(2.0, late) is None                         # the wait starts here
    assert g.poll(2.0 + MATCH_TIMEOUT - 0.01, late) is None and g.phase == 'matching'
    warning = g.poll(2.0 + MATCH_TIMEOUT, late)
    assert warning == (f'no publisher of /current matched within {MATCH_TIMEOUT:g} s: '
                       f'starting anyway; what it publishes before it is matched is not '
                       f'recorded')
    assert g.started          # no current publisher: no answer can come, nothing to hold for


def test_an_unmatched_force_with_a_matched_current_still_holds_after_the_timeout():
    g = gate()
    late = Discovery(True, unmatched=('/force',), current_matched=True)
    g.poll(0.0, late)
    assert 'no publisher of /force matched' in g.poll(MATCH_TIMEOUT, late)
    assert g.phase == 'holding'


def test_without_a_command_subscriber_it_never_starts():
    g = gate(start_timeout=0.0)              # 0: wait forever
    g.on_current()
    for t in (1.0, 100.0, 10_000.0):
        assert g.poll(t, Discovery(False)) is None and g.phase == 'matching'
        assert g.abandon_reason(t, False) is None


@pytest.mark.parametrize('force_seen, subscribed, reason', [
    (False, True, 'no force samples on /force within 3 s: is hardware or sim_plant running?'),
    (False, False, 'no force samples on /force within 3 s'),
    (True, False, 'force samples arrive, but nothing subscribes to /current_command within '
                  '3 s: is hardware or sim_plant running?'),
    (True, True, None),
])
def test_no_plant_within_the_start_timeout_abandons_with_the_reason(
        force_seen, subscribed, reason):
    g = gate(start_timeout=3.0)
    if force_seen:
        g.on_force()
    assert g.abandon_reason(3.0, subscribed) is None               # not yet
    got = g.abandon_reason(3.01, subscribed)
    assert (got is None) if reason is None else got.startswith(reason)


def test_a_started_run_is_never_abandoned():
    g = gate(start_timeout=1.0)
    g.on_current()
    g.poll(0.5, ALL)
    assert g.started and g.abandon_reason(100.0, False) is None
