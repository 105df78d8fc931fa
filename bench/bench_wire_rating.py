"""
Why a drawn wire needs its own rating: what the rig's heating watch sees at 0.9 x 0.4 A.

    python bench/bench_wire_rating.py [--wires 8] [--first-seed 1] [--load-path any]

Per drawn wire (``sma_loop.wire_trial.random_wire``, both physics families):
the load-path stiffness; A_s and A_f under the preload (A + sigma/C_A); the
steady temperature of a cold wire held at the watch's threshold at the
datasheet's rating (0.36 A, 120 s) and the force it then adds to its rest
(the watch needs ``heating_min_rise``, 0.5 N); the time it takes to add it
(inf: never); the steady temperature at 0.4 A; then the rating
``wire_rating`` gives the wire and the time to rise 0.5 N at 0.9 x that
rating (the bound: ``heating_timeout / RISE_MARGIN`` = 13.3 s), and whether
``excite design:=auto`` at 0.4 A is stopped by the watch.  Not a test: it
prints.  Pure python, no DDS.
"""
import argparse
from dataclasses import replace

from sma_hw.plant.characterize import settle
from sma_hw.plant.families import make_wire
from sma_hw.safety import SafetyConfig
from sma_loop.wire_trial import (LOAD_PATHS, MAX_CURRENT, random_wire, record, rise_time,
                                 TrialError, TrialWire)


def main() -> None:
    """Print one row per drawn wire."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--wires', type=int, default=8)
    parser.add_argument('--first-seed', type=int, default=1)
    parser.add_argument('--load-path', default='any', choices=LOAD_PATHS)
    args = parser.parse_args()
    safety = SafetyConfig()
    threshold = safety.heating_fraction * MAX_CURRENT
    print(f'| wire | k N/m | A_s / A_f under preload °C | T at {threshold:.2f} A °C | '
          f'rise at {threshold:.2f} A, steady N | time to rise 0.5 N s | T at 0.4 A °C | '
          'rated A | time to rise at 0.9 x rated s | excite at 0.4 A |')
    print('|---|---:|---|---:|---:|---:|---:|---:|---:|---|')
    for physics in ('cosine', 'sublayer'):
        for seed in range(args.first_seed, args.first_seed + args.wires):
            wire = random_wire(seed, physics, args.load_path)
            p = wire.params
            shift = p.preload / p.area / p.stress_slope_austenite
            at_datasheet = replace(p, max_current=MAX_CURRENT)
            model = make_wire(physics, at_datasheet)
            rest = settle(model, 0.0, 10.0)
            rise = settle(model, threshold, 120.0) - rest
            t_threshold = model.temperature
            model = make_wire(physics, at_datasheet)
            settle(model, MAX_CURRENT, 120.0)
            t_top = model.temperature
            before = rise_time(at_datasheet, physics, threshold, 120.0, safety.heating_min_rise)
            after = rise_time(p, physics, safety.heating_fraction * wire.max_current, 120.0,
                              safety.heating_min_rise)
            datasheet = TrialWire(wire.name, {k: v for k, v in wire.overrides.items()
                                              if k != 'max_current'}, wire.seed, physics)
            try:
                record(datasheet, seed=0)
                excite = 'runs'
            except TrialError as exc:
                excite = 'stopped: ' + str(exc).split('recording: ')[-1].split(', force')[0]
            print(f'| {wire.name} | {p.series_stiffness:.3g} | '
                  f'{p.austenite_start + shift:.1f} / {p.austenite_finish + shift:.1f} | '
                  f'{t_threshold:.1f} | {rise:.2f} | {before:.1f} | {t_top:.1f} | '
                  f'{wire.max_current:.2f} | {after:.1f} | {excite} |', flush=True)


if __name__ == '__main__':
    main()
