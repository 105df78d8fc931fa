"""
The ``reference`` node: publishes a force reference trajectory on ``reference``.

The shape comes from :mod:`sma_control.trajectories`; this node only turns
parameters into a :class:`Waveform` and a timer on the node clock into
samples.  On simulated time (``use_sim_time:=true``) the timer fires as
``/clock`` advances, so in a lockstep simulation the trajectory runs exactly
as fast as the plant does.

Trajectory time starts at the first timer tick (0 s there) and restarts at
the next tick after any accepted parameter change, or when the clock jumps
backwards (a simulation restarted).  After ``duration`` the value reached
then is held and still published, so a controller never sees its reference
go stale.
"""
from typing import Optional

from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import Float64

from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, OK
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import main_for
from sma_control.trajectories import validate_waveform, Waveform, WAVEFORMS

#: highest publishing rate accepted [Hz]
MAX_RATE = 1000.0

PURPOSE = ("Publish a force reference trajectory (N) on 'reference' at 'rate' on the "
           'node clock (simulated time with use_sim_time:=true): constant, step, steps, '
           'sine, triangle, square or random_steps. A parameter change restarts the '
           'trajectory; after duration the last value is held.')

SPECS = (
    ParamSpec('waveform', 'constant', 'trajectory shape',
              constraints=' | '.join(WAVEFORMS)),
    ParamSpec('offset', 7.0, 'constant value, step start, centre of sine/triangle/square/'
              'random_steps', unit='N'),
    ParamSpec('amplitude', 2.5, 'step height (signed), or half peak-to-peak of sine/'
              'triangle/square/random_steps', unit='N'),
    ParamSpec('frequency', 0.05, 'frequency of sine, triangle, square', constraints='> 0',
              unit='Hz'),
    ParamSpec('period', 10.0, 'step time of step; hold time of each level of steps and '
              'random_steps', constraints='> 0', unit='s'),
    ParamSpec('levels', [5.0, 8.0], 'the levels of waveform steps, each held for period',
              element_type=float, unit='N'),
    ParamSpec('seed', 0, 'seed of random_steps (same seed, same sequence)', constraints='>= 0'),
    ParamSpec('rate', 20.0, 'publishing rate on the node clock',
              constraints=f'0 < rate <= {MAX_RATE:g}', unit='Hz'),
    ParamSpec('duration', 0.0, 'length of the trajectory, then its last value is held '
              '(0 = endless)', constraints='>= 0', unit='s'),
)


def waveform_from(values: Values) -> Waveform:
    """Build the trajectory that the parameter values describe."""
    return Waveform(kind=values['waveform'], offset=values['offset'],
                    amplitude=values['amplitude'], frequency=values['frequency'],
                    period=values['period'], seed=values['seed'],
                    duration=values['duration'], levels=tuple(values['levels']))


def validate(values: Values) -> Optional[str]:
    """Return why ``values`` cannot run, or None."""
    rate = values['rate']
    if not 0.0 < rate <= MAX_RATE:
        return f'rate must be in (0, {MAX_RATE:g}] Hz, not {rate}'
    return validate_waveform(waveform_from(values))


def describe(w: Waveform) -> str:
    """Return a one-line human description of ``w`` for logs and diagnostics."""
    if w.kind == 'constant':
        text = f'constant {w.offset:g} N'
    elif w.kind == 'step':
        text = f'step {w.offset:g} -> {w.offset + w.amplitude:g} N at {w.period:g} s'
    elif w.kind == 'steps':
        text = f'steps {list(w.levels)} N, {w.period:g} s each'
    elif w.kind == 'random_steps':
        text = (f'random_steps {w.offset:g} +- {w.amplitude:g} N every {w.period:g} s '
                f'(seed {w.seed})')
    else:
        text = f'{w.kind} {w.offset:g} +- {w.amplitude:g} N at {w.frequency:g} Hz'
    return text + (f' for {w.duration:g} s' if w.duration > 0.0 else '')


class ReferenceNode(Node):
    """Publish ``Waveform.value`` at ``rate`` on the node clock."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('reference', **node_options(**node_kwargs))
        self._pub = self.create_publisher(Float64, topics.REFERENCE, SENSOR_QOS)
        self._diagnostics = DiagnosticsPublisher(self)
        self._timer = None
        self._rate = 0.0
        self._start: Optional[Time] = None
        self._finished = False
        self.waveform = Waveform()
        self._params = ParameterSet(self, SPECS, validate, self._apply)

    def _apply(self, values: Values) -> None:
        self.waveform = waveform_from(values)
        self._start = None
        self._finished = False
        if values['rate'] != self._rate or self._timer is None:
            if self._timer is not None:
                self.destroy_timer(self._timer)
            self._rate = values['rate']
            self._timer = self.create_timer(1.0 / self._rate, self._tick)
        self.get_logger().info(f'reference: {describe(self.waveform)}, {self._rate:g} Hz')
        self._diagnostics.set(OK, describe(self.waveform), {'rate_hz': self._rate})

    def trajectory_time(self, now: Time) -> float:
        """Return seconds since the trajectory started (starting it if needed)."""
        if self._start is None or now < self._start:
            self._start = now
            self._finished = False
        return (now - self._start).nanoseconds * 1e-9

    def _tick(self) -> None:
        t = self.trajectory_time(self.get_clock().now())
        value = self.waveform.value(t)
        self._pub.publish(Float64(data=value))
        self._diagnostics.update_values(trajectory_time_s=f'{t:.3f}', reference_N=f'{value:.4f}')
        if self.waveform.duration > 0.0 and t >= self.waveform.duration and not self._finished:
            self._finished = True
            self.get_logger().info(f'trajectory finished after {self.waveform.duration:g} s: '
                                   f'holding {value:g} N')
            self._diagnostics.set(OK, f'finished, holding {value:g} N')


main = main_for(ReferenceNode)
