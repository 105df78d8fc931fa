"""
The controller's input supervisor: what reaches the law, and the status it reports.

Pure python (no ROS), the controller's twin of ``sma_hw/safety.py``.  The
``controller`` node passes every force sample, reference, ``~/enable``
request and watchdog tick through one :class:`InputSupervisor`, which owns
the law; the node keeps parameters, topics and timers.  In the order applied:

* a NaN/inf force or reference is ignored (counted, a throttled warning),
  and so is a force sample beyond ``FORCE_LIMIT`` (1000 N, ``bounds.py``):
  no wire or load cell of a wire rig reads that, so it is a sensor or
  transport fault, and answering it would drive the law far outside the
  range its arithmetic was validated on;
* a force sample not newer than the last one is ignored: answered again it
  would apply its integral increment twice (unstamped samples are taken in
  arrival order, a stamp older by more than ``force_timeout`` is a
  restarted source);
* the reference is clamped to ``reference_limits``;
* before the first reference, and while disabled: 0 A;
* no force sample for ``force_timeout`` (``WATCHDOG_TICKS`` ticks) -> 0 A and
  ERROR until samples are back; control then resumes from 0 A;
* a law whose model was identified at a sampling time (``hysteresis``:
  ``model.sample_time``) runs only at that rate: the period of the force
  stamps (the median of the last ``PERIOD_WINDOW`` intervals, so one lost or
  late sample does not count) more than ``sample_period_tolerance`` off it ->
  WARN, more than ``sample_period_limit`` off -> 0 A and ERROR until it is
  back within the limit (a rig's ``sample_rate`` changed under a running
  model); control then resumes from 0 A;
* a law with memory (``hysteresis``) follows every sample answered with 0 A
  here, and the samples a force timeout missed (``idle``), so its model
  cools as the wire does;
* otherwise the law's answer, or 0 A and ERROR with the reason if its
  arithmetic did not compute (the law resets; the next sample that computes
  resumes from 0 A);
* a command at or above ``heating_fraction`` of the top current limit for
  ``heating_timeout`` while the force, short of the reference, rose less
  than ``heating_min_rise``: WARN, heating without effect
  (:mod:`sma_control.core.heating_watch`; the rig switches the current off).

What the node should log comes back as :class:`Note` rows (``drain_notes``),
and ``status_changed`` says when the status should be published at once.
"""
from collections import deque, namedtuple
from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Tuple

from sma_control.core.bounds import FORCE_LIMIT
from sma_control.core.controller_kinds import (AnyConfig, Controller, kind_of, make_controller,
                                               reconfigure)
from sma_control.core.heating_watch import HeatingEffectWatch
from sma_control.core.hunting import HuntingConfig, HuntingWatch, validate_hunting_config
from sma_control.core.kind_schema import ModelMemory, SampleTimed
from sma_control.core.operating_range import validate_reference_limits

#: status levels (the values of diagnostic_msgs/DiagnosticStatus)
OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class StateField:
    """One column of ``~/state``: its name (also in ``layout.dim[0].label``), unit, meaning."""

    name: str
    unit: str
    meaning: str
    filled: bool = True    # False: NaN unless the law's ControlStep has it (a kind's own field)


#: The columns of a sample's state row (the node's ``~/state``), in this order: the one
#: table :class:`StateRow`, the label, the view's channels and docs/controller.md's table
#: are made from.  NaN marks a value not computed on that sample (no reference yet,
#: disabled, or not of this model kind: a kind's ``state_fields``).  A new field: a row
#: here (``filled=False`` if only some kinds' laws set it: NaN in the others' rows) and
#: its value in ``InputSupervisor.force_sample``; appended at the end, a layout's fields
#: keep theirs.
STATE_TABLE: Tuple[StateField, ...] = (
    StateField('stamp', 's', '`header.stamp` of the force sample this row answers'),
    StateField('reference', 'N', 'reference used (after clamping)'),
    StateField('force', 'N', 'the force sample'),
    StateField('error', 'N', 'reference − force'),
    StateField('chi', 'model units', 'scheduling variable √max(y, 0); hysteresis: the thermal '
               'state θ'),
    StateField('a1', '—', 'frozen-model a1(χ); hysteresis: −α, the thermal pole'),
    StateField('kp', 'model units', 'proportional gain of this sample (hysteresis: heating '
               'power per N)'),
    StateField('ki', 'model units', 'integral gain of this sample (hysteresis: heating power '
               'per N)'),
    StateField('command', 'A', 'the `current_command` published for this sample'),
    StateField('saturated', '0/1', 'the law asked for a current outside `current_limits`'),
    StateField('enabled', '0/1', 'state of `~/enable`'),
    StateField('theta', '1', "the model's thermal state θ (normalised heating power) at this "
               'sample', False),
    StateField('slope', 'N', 'branch slope dF/dθ in the direction of the error, before '
               '`slope_floor`', False),
    StateField('model_force', 'N', "the model's force at its memory (what it predicts for "
               'this sample)', False),
    StateField('hunting', 'A', "the command's swing p-p while hunting is found in a hold "
               '([hunting](#hunting)), else 0'),
)
#: the field names, in order
STATE_FIELDS: Tuple[str, ...] = tuple(f.name for f in STATE_TABLE)
#: one answered force sample, by name (a named tuple: one is built every sample, and it
#: goes into the Float64MultiArray as it is)
StateRow = namedtuple('StateRow', STATE_FIELDS)
#: a row is built as ``_row(StateRow, values)`` on the per-sample path: a third of the
#: cost of calling ``StateRow(...)`` (0.25 against 0.43 us)
_row = tuple.__new__
#: what follows ``enabled`` in a row no law answered: a kind's own fields NaN, the others 0
_IDLE_TAIL = tuple(0.0 if f.filled else math.nan
                   for f in STATE_TABLE[STATE_FIELDS.index('enabled') + 1:])
#: the field names as ``~/state`` carries them in ``layout.dim[0].label``
STATE_LABEL = ','.join(STATE_FIELDS)
#: index of the command [A] in a state row
COMMAND = STATE_FIELDS.index('command')

#: The watchdog ticks this many times per force_timeout.
WATCHDOG_TICKS = 4

#: event counters (keys of ``InputSupervisor.counts``)
COUNTS = ('samples', 'nan_force', 'implausible_force', 'stale_force', 'nan_reference', 'clamped',
          'saturated', 'timeouts', 'faults', 'heating', 'off_rate', 'hunting')

#: force-stamp intervals whose median is the measured sample period
PERIOD_WINDOW = 21

_NAN = math.nan


@dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor's limits (the ``controller`` parameters of the same names)."""

    reference_limits: Tuple[float, float] = (0.0, 12.0)   # N
    force_timeout: float = 0.5                            # s
    heating_fraction: float = 0.9     # of the top current limit: the heating watch runs above
    heating_timeout: float = 20.0     # s without heating_min_rise of force -> WARN
    heating_min_rise: float = 0.5     # N
    #: relative deviation of the force period from the model's sample time: WARN above
    sample_period_tolerance: float = 0.1
    #: ... 0 A and ERROR above
    sample_period_limit: float = 0.5
    #: hunting: a command swinging more than this fraction of the top current limit p-p ...
    hunting_fraction: float = 0.25
    #: ... over this window [s] of a still reference, the force crossing it -> WARN
    hunting_window: float = 10.0


def validate_supervisor_config(config: SupervisorConfig) -> Optional[str]:
    """Return why ``config`` cannot be used, or None."""
    reason = validate_reference_limits(config.reference_limits)
    if reason:
        return reason
    timeout = config.force_timeout
    if not isinstance(timeout, (int, float)) or not math.isfinite(timeout) or timeout <= 0.0:
        return f'force_timeout must be > 0 s, got {timeout}'
    for name, unit in (('heating_fraction', ''), ('heating_timeout', ' s'),
                       ('heating_min_rise', ' N')):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or value <= 0.0:
            return f'{name} must be > 0{unit}, got {value}'
    if config.heating_fraction > 1.0:
        return f'heating_fraction must be in (0, 1] (of current_limits max), got ' \
               f'{config.heating_fraction}'
    tolerance, limit = config.sample_period_tolerance, config.sample_period_limit
    if not (isinstance(tolerance, (int, float)) and isinstance(limit, (int, float))
            and 0.0 < tolerance < limit and math.isfinite(limit)):
        return (f'sample_period_tolerance and sample_period_limit must be finite with '
                f'0 < tolerance < limit, got {tolerance} and {limit}')
    return validate_hunting_config(HuntingConfig(config.hunting_fraction, config.hunting_window))


@dataclass(frozen=True)
class Note:
    """A line for the node's log."""

    level: str          # 'info', 'warning' or 'error'
    text: str
    throttle: str = ''  # non-empty: a key; the node repeats a key at most every few seconds


@dataclass(frozen=True)
class Status:
    """The supervisor's status, for ``/diagnostics``."""

    level: int                  # OK, WARN or ERROR
    message: str
    values: Dict[str, object]


def kp_warning_over(config: AnyConfig, reference_limits: Tuple[float, float]) -> Optional[str]:
    """Return a warning if kp <= 0 somewhere over ``reference_limits`` [N], else None."""
    return kind_of(config.kind).kp_warning(config, reference_limits)


def gain_range(config: AnyConfig, reference_limits: Tuple[float, float]) -> str:
    """
    Describe the gains the law places over ``reference_limits`` (model units).

    For the log of an accepted model change: ``kp 1992 .. 2046, kI 243.9``.
    The hysteresis kind's gains follow the Preisach branch slope at every
    sample, so it is described by its poles and thermal pole instead.
    """
    return kind_of(config.kind).gain_range(config, reference_limits)


class InputSupervisor:
    """Guards the law's inputs, runs the force watchdog and keeps the status."""

    def __init__(self, law_config: AnyConfig, config: SupervisorConfig,
                 force_topic: str = 'force') -> None:
        """Start disabled from nothing: enabled, no reference, no sample yet."""
        self._force_topic = force_topic   # for the text of the start-up timeout
        self._law: Optional[Controller] = None
        self._reference: Optional[float] = None       # N, clamped
        self._reference_raw: Optional[float] = None   # N, as received
        self._clamped = False
        self._enabled = True
        self._timed_out = False
        self._silent_ticks = 0
        self._last_stamp = 0.0   # s, newest accepted force stamp (0: none / unstamped)
        self._intervals: deque = deque(maxlen=PERIOD_WINDOW)   # s, between stamped samples
        self._period = _NAN        # s, their median once the window is full
        self._rate_level = OK      # OK, WARN (beyond the tolerance) or ERROR (beyond the limit)
        self._kp_warning: Optional[str] = None
        self._fault: Optional[str] = None   # the law's last non-finite sample, until one computes
        self._last_fault = ''               # the reason of the last one, for the status
        self.last_step = None
        self._last_command: Optional[float] = None   # A, the last command of the law
        self._heating = HeatingEffectWatch()
        self._heat_threshold = math.inf               # A, set by configure
        self._hunting = HuntingWatch()                # replaced by configure
        self.counts: Dict[str, int] = {name: 0 for name in COUNTS}
        self._counts_at_tick = dict(self.counts)
        self.notes: List[Note] = []
        self.status_changed = True
        self.configure(law_config, config)

    # -- configuration ------------------------------------------------------
    @property
    def law(self) -> Controller:
        """Return the control law in use."""
        return self._law

    @property
    def config(self) -> SupervisorConfig:
        """Return the limits in force."""
        return self._config

    @property
    def watchdog_period(self) -> float:
        """Return the period [s] the node's watchdog timer should tick at."""
        return self._config.force_timeout / WATCHDOG_TICKS

    @property
    def enabled(self) -> bool:
        """Tell whether control is on (the ``~/enable`` service)."""
        return self._enabled

    def configure(self, law_config: AnyConfig, config: SupervisorConfig) -> None:
        """
        Use a new law configuration and limits, bumplessly (the law keeps its state).

        Raises ValueError (and changes nothing) if either is invalid.
        """
        reason = validate_supervisor_config(config)
        if reason:
            raise ValueError(reason)
        if self._law is None:
            self._law = make_controller(law_config)
        else:
            self._law = reconfigure(self._law, law_config)
        law = self._law
        # a law with a model memory (ModelMemory) follows the samples answered without
        # it; a SampleTimed law (hysteresis, pi) holds only at its sample time
        self._memory: Optional[ModelMemory] = law if isinstance(law, ModelMemory) else None
        self._sample_time = law.sample_time if isinstance(law, SampleTimed) else None
        self._config = config
        self._heat_threshold = config.heating_fraction * law_config.current_limits[1]
        self._configure_hunting(law_config, config)
        self._check_period()
        self._kp_warning = kp_warning_over(law_config, config.reference_limits)
        if self._kp_warning:
            self._note('warning', f'over reference_limits: {self._kp_warning}')
        if self._reference_raw is not None:
            self._set_reference(self._reference_raw)
        self.status_changed = True

    # -- per-sample path ----------------------------------------------------
    def force_sample(self, force: float, stamp: float) -> Optional[StateRow]:
        """
        Answer one force sample [N] stamped ``stamp`` [s] (0: unstamped).

        Return its state row (a :class:`StateRow`: ``row.command`` [A]), or
        None if it gets no command (non-finite, duplicated or out of order, or
        beyond ``FORCE_LIMIT``).
        """
        if not math.isfinite(force):
            self.counts['nan_force'] += 1
            self._note('warning', f'ignored a non-finite force sample ({force}): '
                       'no command for it', 'nan_force')
            return None
        if not abs(force) <= FORCE_LIMIT:
            self.counts['implausible_force'] += 1
            self._note('warning', f'ignored a force sample of {force:g} N, beyond '
                       f'+-{FORCE_LIMIT:g} N (no wire reads that: a sensor fault?): no command '
                       'for it', 'implausible_force')
            return None
        previous = self._last_stamp
        if not self._is_new_sample(stamp):
            return None
        if previous > 0.0 and stamp > previous:
            self._intervals.append(stamp - previous)
            if len(self._intervals) == PERIOD_WINDOW:
                self._period = sorted(self._intervals)[PERIOD_WINDOW // 2]
                self._check_period()
        self._silent_ticks = 0
        if self._timed_out:
            self._timed_out = False
            if self._memory is not None:
                self._memory.idle(self._missed_samples(previous, stamp))
            self._note('info', 'force samples are back: control resumes from 0 A')
            self.status_changed = True
        counts = self.counts
        counts['samples'] += 1
        reference = self._reference
        if reference is None or not self._enabled or self._rate_level == ERROR:
            self._end_heating()
            self._end_hunting()
            if self._memory is not None:
                self._memory.idle(1, 0.0)
            return _row(StateRow, (stamp, _NAN if reference is None else reference, force, _NAN,
                                   _NAN, _NAN, _NAN, _NAN, 0.0, 0.0,
                                   1.0 if self._enabled else 0.0) + _IDLE_TAIL)
        step = self._law.step(force, reference)
        command = step.command
        fault = step.fault
        if fault is None and not math.isfinite(command):   # any law: never a NaN out
            self._law.reset(0.0)
            fault = f'the law returned a non-finite command ({command}): 0 A, state reset'
            command = 0.0
        if fault is not None or self._fault is not None:
            self._fault_changed(fault)
        if step.saturated:
            counts['saturated'] += 1
        self.last_step = step
        self._last_command = command
        config = self._config
        heating = self._heating.update(force, reference, command, stamp, self._heat_threshold,
                                       config.heating_timeout, config.heating_min_rise)
        if heating is not None:
            self._heating_changed(heating)
        hunting = self._watch_hunting(stamp, reference, force, command)
        return _row(StateRow, (stamp, reference, force, step.error, step.chi, step.a1, step.kp,
                               step.ki, command, 1.0 if step.saturated else 0.0, 1.0, step.theta,
                               step.slope, step.model_force, hunting))

    def _check_period(self) -> None:
        """Compare the measured force period with the model's sample time (module docstring)."""
        expected = self._sample_time
        level = OK
        if expected and self._period == self._period:     # a sample time, and a measured period
            off = abs(self._period - expected) / expected
            config = self._config
            level = (ERROR if off > config.sample_period_limit
                     else WARN if off > config.sample_period_tolerance else OK)
        if level == self._rate_level:
            return
        was, self._rate_level = self._rate_level, level
        self.status_changed = True
        if level == ERROR:
            self.counts['off_rate'] += 1
            self._law.reset(0.0)
            self._note('error', self._rate_text())
        elif level == WARN:
            self._note('warning', self._rate_text())
        if was == ERROR and level != ERROR:
            self._note('info', f'force samples every {self._period:.4g} s again, within '
                       f'sample_period_limit of the model\'s {expected:g} s: control resumes '
                       'from 0 A')

    def _rate_text(self) -> str:
        expected = self._sample_time
        off = abs(self._period - expected) / expected
        if self._rate_level == ERROR:
            return (f'force samples come every {self._period:.4g} s ({1.0 / self._period:.4g} '
                    f'Hz), the model was identified at {expected:g} s (model.sample_time): '
                    f'{off:.0%} off, more than sample_period_limit '
                    f'{self._config.sample_period_limit:.0%}: commanding 0 A (restore the '
                    "rig's sample_rate, or load a model identified at this rate)")
        return (f'force samples come every {self._period:.4g} s, the model was identified at '
                f'{expected:g} s (model.sample_time): {off:.0%} off, more than '
                f'sample_period_tolerance {self._config.sample_period_tolerance:.0%}')

    @property
    def measured_period(self) -> float:
        """Return the median force-stamp interval [s] (NaN until PERIOD_WINDOW intervals)."""
        return self._period

    def _missed_samples(self, previous: float, t: float) -> int:
        """Return how many samples a force timeout missed between stamps ``previous`` and ``t``."""
        sample_time = self._sample_time
        if not (sample_time and previous > 0.0 and t > previous):
            return 0
        return max(int(round((t - previous) / sample_time)) - 1, 0)

    def _is_new_sample(self, t: float) -> bool:
        last = self._last_stamp
        if t == 0.0 or last == 0.0 or t > last:
            self._last_stamp = t
            return True
        if last - t >= self._config.force_timeout:
            self._note('info', f'force stamps went back {last - t:.3f} s (> force_timeout): '
                       'a restarted source, new time base')
            self._last_stamp = t
            return True
        self.counts['stale_force'] += 1
        self._note('warning', f'ignored a force sample stamped {t:.6f} s, not newer than the '
                   f'last one ({last:.6f} s): duplicated or out of order, no command for it',
                   'stale_force')
        return False

    def _end_heating(self) -> None:
        """Forget a stretch of high command (0 A given: disabled, no reference, timed out)."""
        if self._heating.since is not None and self._heating.clear():
            self._heating_changed(False)

    def _episode_changed(self, count: str, started: Optional[str], ended: str) -> None:
        """Report the start (``started``: the warning, counted in ``count``) or the end."""
        self.status_changed = True
        if started is not None:
            self.counts[count] += 1
            self._note('warning', started)
        else:
            self._note('info', ended)

    def _heating_changed(self, started: bool) -> None:
        """Report the start or the end of heating without effect."""
        warning = (f'{self._heating.warning} (slack wire, detached load cell or a reference '
                   'out of reach? the rig switches off after its own heating_timeout)')
        self._episode_changed('heating', warning if started else None,
                              'heating has effect again: the force rises, or the command '
                              'left the top of current_limits')

    # -- hunting in a hold (sma_control.core.hunting): all of its wiring is here --------
    def _configure_hunting(self, law_config: AnyConfig, config: SupervisorConfig) -> None:
        """Use the hunting thresholds of ``config`` (a change starts a new window)."""
        wanted = HuntingConfig(config.hunting_fraction, config.hunting_window,
                               law_config.current_limits[1])
        if wanted != self._hunting.config:
            self._end_hunting()
            self._hunting = HuntingWatch(wanted)

    def _watch_hunting(self, stamp: float, reference: float, force: float,
                       command: float) -> float:
        """Take an answered sample; return the ``hunting`` field (swing [A], 0 if none)."""
        changed = self._hunting.update(stamp, reference, force, command)
        if changed is not None:
            self._hunting_changed(changed)
        return self._hunting.swing

    def _end_hunting(self) -> None:
        """Forget the window (0 A given: disabled, no reference, timed out)."""
        if self._hunting.reset():
            self._hunting_changed(False)

    def _hunting_changed(self, started: bool) -> None:
        """Report the start or the end of hunting."""
        warning = (f'{self._hunting.finding.describe()} (the loop gain is too high for this '
                   'wire: lower it, e.g. slower poles, or tune on the wire)' if started else None)
        self._episode_changed('hunting', warning,
                              'hunting has stopped: the command no longer swings across '
                              'hunting_fraction of its range')

    def _fault_changed(self, fault: Optional[str]) -> None:
        """Count and report a sample the law could not compute, or the first one after."""
        first = self._fault is None
        self._fault = fault
        if fault is None:
            self._note('info', 'the control law computes finitely again: '
                       'control resumes from 0 A')
        else:
            self.counts['faults'] += 1
            self._last_fault = fault
            self._note('error', fault, 'fault')
        if first or fault is None:
            self.status_changed = True

    # -- reference, enable, watchdog ----------------------------------------
    def reference(self, value: float) -> None:
        """Take a new reference [N]: ignored if not finite, else clamped to the limits."""
        if not math.isfinite(value):
            self.counts['nan_reference'] += 1
            self._note('warning', f'ignored a non-finite reference ({value}): keeping '
                       f'{self._reference if self._reference is not None else "none"}',
                       'nan_reference')
            return
        self._set_reference(value)

    def _set_reference(self, value: float) -> None:
        self._reference_raw = value
        lo, hi = self._config.reference_limits
        clamped = lo if value < lo else hi if value > hi else value
        if clamped != value:
            self.counts['clamped'] += 1
            self._note('warning', f'reference {value:g} N outside reference_limits '
                       f'[{lo:g}, {hi:g}] N: clamped to {clamped:g} N', 'clamped')
        first = self._reference is None
        clamp_changed = (clamped != value) != self._clamped
        self._clamped = clamped != value
        self._reference = clamped
        if first:
            self._note('info', f'first reference {clamped:g} N: control starts')
        if first or clamp_changed:
            self.status_changed = True

    def set_enabled(self, on: bool) -> Tuple[bool, str]:
        """
        Enable or disable control; return (whether it changed, the answer for the caller).

        A change resets the law (0 A; back on, control resumes from 0 A
        without a proportional kick); a repeated request changes nothing.
        """
        on = bool(on)
        if on == self._enabled:
            return False, f"already {'enabled' if on else 'disabled'}"
        self._enabled = on
        self._law.reset(0.0)
        message = ('enabled: control resumes from 0 A' if on
                   else 'disabled: commanding 0 A, integrator reset')
        self._note('info', message)
        self.status_changed = True
        return True, message

    def tick(self) -> Tuple[bool, Status]:
        """
        Advance the watchdog one tick; return (command 0 A now, the status to publish).

        ``WATCHDOG_TICKS`` ticks without a force sample time out: the law
        resets and every tick commands 0 A until samples are back.  The
        warnings about ignored inputs last until the tick after the last one.
        """
        self._silent_ticks += 1
        counts = self.counts
        if not self._timed_out and self._silent_ticks >= WATCHDOG_TICKS:
            self._timed_out = True
            counts['timeouts'] += 1
            self._law.reset(0.0)
            self._end_heating()
            self._end_hunting()
            # normal while the force source starts: say it, without alarm
            self._note('error' if counts['samples'] else 'warning', self._timeout_text())
        status = self.status()
        self._counts_at_tick = dict(counts)
        return self._timed_out, status

    def _timeout_text(self) -> str:
        timeout = self._config.force_timeout
        if not self.counts['samples']:
            return (f"no force sample received yet on '{self._force_topic}'"
                    f' (force_timeout {timeout:g} s): commanding 0 A')
        return f'no force sample for {timeout:g} s (force_timeout): commanding 0 A'

    # -- reporting ----------------------------------------------------------
    def _note(self, level: str, text: str, throttle: str = '') -> None:
        self.notes.append(Note(level, text, throttle))

    def drain_notes(self) -> List[Note]:
        """Return the notes since the last call, and forget them."""
        notes, self.notes = self.notes, []
        return notes

    def status(self) -> Status:
        """Return the status now (the first case that holds) and clear ``status_changed``."""
        self.status_changed = False
        counts, before = self.counts, self._counts_at_tick
        new = {name: counts[name] - before[name] for name in COUNTS}
        if self._timed_out:
            level, message = ERROR, self._timeout_text()
        elif self._fault is not None or new['faults']:
            level, message = ERROR, self._fault or self._last_fault
        elif self._rate_level == ERROR:
            level, message = ERROR, 'force period off model.sample_time: commanding 0 A'
        elif self._heating.warning and self._enabled:
            level, message = WARN, self._heating.warning
        elif self._hunting.finding is not None and self._enabled:
            level, message = WARN, self._hunting.finding.describe()
        elif not self._enabled:
            level, message = OK, 'disabled (~/enable false): commanding 0 A'
        elif self._reference is None:
            level, message = OK, 'waiting for the first reference: commanding 0 A'
        elif new['nan_force'] or new['nan_reference']:
            level, message = WARN, (f"ignored non-finite inputs: {counts['nan_force']} force, "
                                    f"{counts['nan_reference']} reference samples so far")
        elif new['implausible_force']:
            level, message = WARN, (f"ignored force samples beyond +-{FORCE_LIMIT:g} N (a sensor "
                                    f"fault?): {counts['implausible_force']} so far")
        elif new['stale_force']:
            level, message = WARN, (f"ignored duplicated or out-of-order force samples: "
                                    f"{counts['stale_force']} so far")
        elif self._rate_level == WARN:
            level, message = WARN, 'force period off model.sample_time (within the limit)'
        elif self._clamped:
            level, message = WARN, (f'reference {self._reference_raw:g} N clamped to '
                                    f'{self._reference:g} N (reference_limits)')
        elif self._kp_warning:
            level, message = WARN, self._kp_warning
        else:
            level, message = OK, 'controlling'
        step = self.last_step
        values = {
            'force samples': counts['samples'],
            'non-finite force samples ignored': counts['nan_force'],
            'implausible force samples ignored': counts['implausible_force'],
            'stale force samples ignored': counts['stale_force'],
            'non-finite references ignored': counts['nan_reference'],
            'references clamped': counts['clamped'],
            'saturated samples': counts['saturated'],
            'force timeouts': counts['timeouts'],
            'non-finite law samples (0 A)': counts['faults'],
            'heating without effect warnings': counts['heating'],
            'hunting warnings': counts['hunting'],
            'high command without force rise [s]':
                f'{self._heating.elapsed(self._last_stamp):.2f}',
            'force period [s]': 'not measured yet' if self._period != self._period
            else f'{self._period:.6g}',
            'force period off model.sample_time (0 A)': counts['off_rate'],
            'enabled': self._enabled,
            'reference [N]': 'none' if self._reference is None else f'{self._reference:g}',
            'last command [A]': 'none' if step is None else f'{self._last_command:.6g}',
            'last kp': 'none' if step is None else f'{step.kp:.6g}',
            'last ki': 'none' if step is None else f'{step.ki:.6g}',
        }
        memory = self._memory
        values.update(memory.model_status() if memory is not None
                      else {'model kind': self._law.config.kind})
        return Status(level, message, values)
