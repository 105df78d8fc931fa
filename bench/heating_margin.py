"""
How close normal operation comes to the rig's heating-without-effect rule.

Prints, per preset, the time a cold wire held at the watch's threshold
current (``heating_fraction`` x ``max_current``) takes to pull
``heating_min_rise`` above its rest force, the figure the default
``heating_timeout`` is derived from (docs/safety.md); then, for every demo
run (both presets, every trajectory and controller, full length, on the
in-process engine, which applies the rig's rule), the longest stretch of
current at or above the threshold, the longest of those without the force
answering, and whether the rule tripped; last, the same for ``excite``'s
open-loop experiments on both presets (its default PRS, and ``design:=auto``:
the staircase, then the main PRS designed from what it found), through the
simulated rig and the rig's per-sample check, one command per sample as in
lockstep.

    python bench/heating_margin.py [--quick] [--fractions 0.9 0.95 1.0]
"""
import argparse
import sys
import time

from sma_control.core.parameters import read_controller_file
from sma_control.ident.auto_design import design_from_findings
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.staircase import analyse_staircase, StaircaseDesign
from sma_hw.backends import SimulatedRig
from sma_hw.plant.presets import preset
from sma_hw.plant.wire import SmaWire
from sma_hw.safety import SafetyConfig
from sma_loop.demo import CONTROLLERS, model_file, PRESETS
from sma_loop.engine import LoopController, run_loop, WirePlant
from sma_control.trajectories import paper_trajectories


def time_to_answer(name: str, current: float, rise: float, limit: float = 300.0) -> float:
    """Return the time [s] a cold wire at ``current`` takes to rise ``rise`` N (inf if never)."""
    wire = SmaWire(preset(name), seed=0)
    rest = wire.tension
    t = 0.0
    while t < limit:
        wire.step(current, 0.05)
        t += 0.05
        if wire.tension >= rest + rise:
            return t
    return float('inf')


class WatchedPlant(WirePlant):
    """The engine's wire plant, recording the heating watch's longest stretches."""

    def start(self) -> None:
        """Start as the rig does, with empty records."""
        super().start()
        self.longest_high = 0.0
        self.longest_unanswered = 0.0
        self._high_since = None

    def sample(self, t: float) -> float:
        """Sample as the rig does, then record the watch's state."""
        force = super().sample(t)
        if self.current >= self.safety.heating_threshold:
            if self._high_since is None:
                self._high_since = t
            self.longest_high = max(self.longest_high, t - self._high_since)
        else:
            self._high_since = None
        self.longest_unanswered = max(self.longest_unanswered,
                                      self.supervisor.heating.unanswered(t))
        return force


def open_loop(name: str, currents, safety: SafetyConfig):
    """Run ``currents`` [A], one per 20 Hz sample, through the simulated rig and its check."""
    from sma_hw.safety import SafetySupervisor
    rig = SimulatedRig(preset(name), seed=0, name=name)
    rig.open()
    supervisor = SafetySupervisor(safety)
    applied, forces, high, longest_high, longest = 0.0, [], None, 0.0, 0.0
    for k, current in enumerate(currents):
        t = k * 0.05
        reading = rig.sample(t)
        forces.append(reading.force)
        if supervisor.check_sample(reading.force, reading.saturated, applied, t):
            return forces, longest_high, longest, supervisor.fault
        if applied >= safety.heating_threshold - 1e-9:
            high = t if high is None else high
            longest_high = max(longest_high, t - high)
        else:
            high = None
        longest = max(longest, supervisor.heating.unanswered(t))
        applied = rig.apply(supervisor.command(float(current), t).current, t)
    return forces, longest_high, longest, ''


def excite_margins(safety: SafetyConfig) -> float:
    """Print excite's experiments' stretches on both presets; return the longest unanswered."""
    worst = 0.0
    for name in PRESETS:
        runs = [('default PRS', PrsDesign().sequence())]
        stairs = StaircaseDesign().sequence()
        forces, *rest = open_loop(name, stairs, safety)
        runs.append(('auto: staircase', stairs))
        findings = analyse_staircase(stairs, forces, 20.0)
        design = design_from_findings(findings, 0.4, PrsDesign().samples, 20.0)
        runs.append((f'auto: main PRS, levels {list(design.levels)}, holds '
                     f'{design.hold_min:g}-{design.hold_max:g} s', design.sequence()))
        for label, currents in runs:
            _, longest_high, longest, fault = open_loop(name, currents, safety)
            worst = max(worst, longest)
            print(f'  {name:12s} {label:70s} {longest_high:6.2f} / {longest:5.2f}  '
                  f'{"TRIPPED: " + fault if fault else "ok"}')
    return worst


def main() -> None:
    """Print the cold-wire rise times and the demo runs' margins."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help="the demo's quick trajectories")
    parser.add_argument('--fractions', type=float, nargs='+', default=[0.9, 0.95, 1.0])
    args = parser.parse_args()
    safety = SafetyConfig()
    print(f'defaults: heating_fraction {safety.heating_fraction}, heating_timeout '
          f'{safety.heating_timeout} s, heating_min_rise {safety.heating_min_rise} N')
    print('\ncold wire held at fraction x 0.4 A: time to rise heating_min_rise above rest [s]')
    for name in PRESETS:
        params = preset(name)
        rise = safety.heating_min_rise
        cells = [f'{f:g}: {time_to_answer(name, f * params.max_current, rise):.2f}'
                 for f in args.fractions]
        print(f'  {name:12s} thermal time constant {params.thermal_time_constant:.2f} s; '
              + ', '.join(cells))
    print('\ndemo runs (in-process engine, the rig\'s rule applied): longest stretch at '
          '>= threshold / longest without answer [s]')
    trajectories = paper_trajectories(args.quick)
    worst = 0.0
    started = time.monotonic()
    for name in PRESETS:
        for trajectory in trajectories.values():
            for controller, (kind, deadband) in CONTROLLERS.items():
                values = read_controller_file(model_file(kind, name, {}))
                if deadband:
                    values['error_deadband'] = 0.1
                plant = WatchedPlant(name, 0, safety=safety)
                result = run_loop(LoopController.from_parameters(values), plant,
                                  trajectory.waveform, trajectory.duration)
                worst = max(worst, plant.longest_unanswered)
                print(f'  {name:12s} {trajectory.name:13s} {controller:24s} '
                      f'{plant.longest_high:6.2f} / {plant.longest_unanswered:5.2f}  '
                      f'{"TRIPPED: " + result.failure if result.failure else "ok"}')
    print('\nexcite (open loop, the rig\'s rule applied): longest stretch at >= threshold / '
          'longest without answer [s]')
    worst = max(worst, excite_margins(safety))
    print(f'\nlongest unanswered stretch over all runs: {worst:.2f} s '
          f'(heating_timeout {safety.heating_timeout:g} s); '
          f'{time.monotonic() - started:.0f} s')
    sys.stdout.flush()


if __name__ == '__main__':
    main()
