"""
When ``excite``'s experiment may start, and when to give up waiting for a plant.

A command is worth sending only if the plant receives it and its answers
reach the bag.  ``force`` and ``current`` use reliable, volatile QoS: a
message published before its publisher has matched excite's subscription is
never delivered.  Discovery is not symmetric: excite can see the plant's
``current`` publisher matched to its subscription while the plant has not
yet matched excite's subscription to its publisher, so the plant's first
answers would be lost (and ``identify`` would drop the leading samples).
Nothing on excite's side can see the plant's view; only a ``current``
message that arrives proves it.  So the start has three phases:

* ``matching``: wait until ``current_command`` has a subscriber and the
  ``force`` and ``current`` subscriptions a publisher (excite's view); if
  force or current stays unmatched for ``match_timeout``, go on with a
  warning (what it publishes before it matches is not recorded);
* ``holding``: send 0 A for every force sample (event mode) or tick (timer
  mode) -- not part of the experiment and not recorded -- until the first
  ``current`` message arrives: then the plant received a command and its
  answer reached excite.  Skipped when no ``current`` publisher matched; after
  ``answer_timeout`` without an answer, go on with a warning;
* ``started``: the experiment runs from the next force sample (or tick) on.

Before the start, no force sample within ``start_timeout`` or no subscriber
of ``current_command`` by then abandons the run.  Pure: fed with what the
node sees and its wall clock, no rclpy.
"""
from dataclasses import dataclass
from typing import Optional, Sequence

#: wall time to wait, once the command has a subscriber, for the force and current
#: subscriptions to be matched to a publisher; then the experiment starts anyway [s]
MATCH_TIMEOUT = 5.0
#: wall time to hold 0 A waiting for the first current message; then it starts anyway [s]
ANSWER_TIMEOUT = 5.0
PHASES = ('matching', 'holding', 'started')

__all__ = ['ANSWER_TIMEOUT', 'Discovery', 'MATCH_TIMEOUT', 'PHASES', 'StartGate']


@dataclass(frozen=True)
class Discovery:
    """What excite sees matched now (its side of discovery)."""

    command_subscribed: bool          # current_command has a subscriber
    unmatched: Sequence[str] = ()     # force/current topics whose subscription has no publisher
    current_matched: bool = True      # the current subscription has a publisher


class StartGate:
    """The start's phases (module doc): fed force/current arrivals and polled with the time."""

    def __init__(self, now: float, start_timeout: float, force_topic: str, command_topic: str,
                 match_timeout: float = MATCH_TIMEOUT,
                 answer_timeout: float = ANSWER_TIMEOUT) -> None:
        """Start waiting at ``now`` [s, wall]; the topic names are for the messages."""
        self.phase = 'matching'
        self.force_seen = False           # a force sample arrived
        self.answered = False             # a current message arrived
        self.held = 0                     # 0 A commands sent while holding
        self._t0 = now
        self._start_timeout = start_timeout
        self._match_timeout = match_timeout
        self._answer_timeout = answer_timeout
        self._force_topic = force_topic
        self._command_topic = command_topic
        self._matching_since: Optional[float] = None
        self._holding_since: Optional[float] = None

    @property
    def started(self) -> bool:
        """Tell whether the experiment runs."""
        return self.phase == 'started'

    def on_force(self) -> None:
        """Note that a force sample arrived."""
        self.force_seen = True

    def on_current(self) -> None:
        """Note that a current message arrived: the plant's answers reach excite."""
        self.answered = True

    def hold(self) -> float:
        """Count one 0 A command sent while holding; return it [A]."""
        self.held += 1
        return 0.0

    def poll(self, now: float, seen: Discovery) -> Optional[str]:
        """Advance the phase at ``now`` [s, wall]; return a warning to log, or None."""
        warning = None
        if self.phase == 'matching':
            warning = self._poll_matching(now, seen)
            if self.phase == 'matching':
                return None
        if self.phase == 'holding':
            if self.answered:
                self.phase = 'started'
            elif now - self._holding_since >= self._answer_timeout:
                self.phase = 'started'
                warning = (f'no current message answered the 0 A commands ({self.held} '
                           f'sent) within {self._answer_timeout:g} s: starting anyway; the '
                           f'first answers may be missing from the bag')
        return warning

    def _poll_matching(self, now: float, seen: Discovery) -> Optional[str]:
        if not seen.command_subscribed:
            return None
        warning = None
        if seen.unmatched:
            if self._matching_since is None:
                self._matching_since = now
            if now - self._matching_since < self._match_timeout:
                return None
            warning = (f'no publisher of {" and ".join(seen.unmatched)} matched within '
                       f'{self._match_timeout:g} s: starting anyway; what it publishes '
                       f'before it is matched is not recorded')
        # with no current publisher no answer can come: nothing to hold for
        self.phase = 'holding' if seen.current_matched else 'started'
        self._holding_since = now
        return warning

    def abandon_reason(self, now: float, command_subscribed: bool) -> Optional[str]:
        """Return why to give up at ``now`` [s, wall] (no plant found in time), or None."""
        if (self.started or self._start_timeout <= 0
                or now - self._t0 <= self._start_timeout):
            return None
        if not self.force_seen:
            return (f'no force samples on {self._force_topic} within '
                    f'{self._start_timeout:g} s: is hardware or sim_plant running?')
        if not command_subscribed:
            return (f'force samples arrive, but nothing subscribes to {self._command_topic} '
                    f'within {self._start_timeout:g} s: is hardware or sim_plant running?')
        return None
