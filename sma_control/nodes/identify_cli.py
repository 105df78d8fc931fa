"""
``identify``: fit the wire's models to a bag, validate them, write the controller's parameter file.

A short-lived rclpy node, so its options are ROS parameters like every other
executable's (``--ros-args -p bag:=... -p output:=...``) and ``apply_to`` can
reach a running controller's parameter service.  Order of work, so that a
bad input writes nothing: check the parameters and every output path
(folder exists and is writable, names free unless ``overwrite``, output and
report apart), read and align the bag, fit, and only then write the
parameter file and the report under temporary names and give them their
final names all at once, each only if still free (``output_files``), then
push to the controller if asked.  Exit status: 0 on success, 1 when the data or the
controller refused, 2 for invalid parameters.  The kinds fitted, their validation
(on ``validation_bag``, or the last 25 % held out) and the choice of ``model:=auto``
are ``sma_control.ident.model_kinds``'s.

The fitting modules (scipy) are imported when the work starts, not with
this module, so ``identify --help`` answers at once.
"""
from __future__ import annotations

import math
import os
import sys
from typing import Dict, List, Optional, TYPE_CHECKING

import rclpy
from rclpy.node import Node

from sma_control.core.controller_kinds import FILE_OPTIONS
from sma_control.core.gains import validate_poles
from sma_control.ident.align import DEFAULT_TOLERANCE, AlignmentError, align
from sma_control.ident.bag_io import BagError, read_bag
from sma_control.ident.data import DataError
from sma_control.ident.param_file import params_text
from sma_control.output_files import check_outputs, NewFiles, OutputError
from sma_control.rosutil import cli
from sma_control.rosutil.apply_params import ApplyError, ParameterPusher
from sma_control.rosutil.params import ParameterSet, ParamSpec, Values
from sma_control.rosutil.runner import ConfigurationError, init_ros

if TYPE_CHECKING:
    from sma_control.ident.hysteresis_fit import HysteresisFit, HysteresisOptions
    from sma_control.ident.model_kinds import Comparison
    from sma_control.ident.pipeline import Identification, Options


PURPOSE = ('Fit the wire\'s models to a rosbag2 bag of \'force\' and \'current\' (e.g. '
           'recorded by excite): linear, state-dependent (TVP) or hysteresis (thermal state '
           'and Preisach operator), or all three (model:=auto); validate them on a second '
           "bag or the held-out end of this one; write the controller's parameter file, a "
           'report folder with summary.json and plots, and/or push the model to a running '
           'controller (apply_to). Runs once and exits: 0 done, 1 the data or the controller '
           'refused, 2 invalid parameters.')

SPECS = [
    ParamSpec('bag', '', 'rosbag2 bag: a folder with metadata.yaml, or a .mcap/.db3 file'),
    ParamSpec('force_topic', 'force', 'geometry_msgs/WrenchStamped topic (wrench.force.z, N)'),
    ParamSpec('current_topic', 'current', "std_msgs/Float64 topic of the current (A); "
              "'current' falls back to current_command when the bag has no current"),
    ParamSpec('structure_min', [1, 1, 1], 'smallest {n, m, delta} searched (model orders '
              'and delay in samples)'),
    ParamSpec('structure_max', [3, 3, 3], 'largest {n, m, delta} searched'),
    ParamSpec('normalize', True, "scale force and current to 0..1 by the data's min and max "
              "(the paper's eqs. 1-2); false: newtons and amperes as recorded"),
    ParamSpec('input', 'auto', "model input: 'current' (u = I), 'current_squared' (u = I^2) "
              "or 'auto' (both fitted, the better TVP simulation is written)",
              constraints='auto | current | current_squared'),
    ParamSpec('a1_order', 1, 'polynomial order of a1(chi) = c0 + c1 chi + ...',
              value_range=(0, 5)),
    ParamSpec('model', 'auto', "model written to output: 'tvp' (a1 depends on chi), "
              "'linear' (first-order {1,1,1}, fixed gains), 'hysteresis' (thermal state and "
              "Preisach operator, docs/hysteresis.md) or 'auto' (all three fitted, the best "
              'validation R_T^2 written)', constraints='tvp | linear | hysteresis | auto'),
    ParamSpec('validation_bag', '', "a second recording of the same wire: the written model "
              "is simulated on it from its first sample and scored ('' = hold out the last "
              '25 % of bag, then fit the written model on the whole bag)'),
    ParamSpec('hysteresis_intervals', 0, 'hysteresis model: grid intervals n (n(n+1)/2 '
              'relay cells); 0 = chosen among 8, 12, 16, 20, 24 by held-out error',
              value_range=(0, 100)),
    ParamSpec('hysteresis_max_samples', 100000, 'hysteresis model: above this many samples '
              'the weights are fitted on every D-th sample (said in the output)',
              value_range=(1000, 1_000_000_000)),
    ParamSpec('part', 'auto', "samples fitted and validated: 'whole' bag, 'main' (without the "
              "staircase that excite design:=auto records first) or 'auto' (main when the bag "
              "has that staircase: it is far from the PRS the models are fitted for and "
              "costs the tvp and linear fits most of their R_T^2)",
              constraints='auto | whole | main'),
    ParamSpec('poles', [0.8, 0.8], 'closed-loop poles written to output (each in (0, 1))'),
    ParamSpec('output', '', "controller parameter file to write ('' = none)"),
    ParamSpec('report', '', "folder for summary.json and the plots (the TVP fit adds "
              "sdp_a1.csv; docs/hysteresis.md lists them) ('' = none)"),
    ParamSpec('comment', '', "a line of provenance written at the top of output "
              "(e.g. which rig and wire the bag came from)"),
    ParamSpec('overwrite', False, 'replace an existing output file or report files'),
    ParamSpec('apply_to', '', "controller node to push the model to, e.g. 'controller' or "
              "'/left_wire/controller' ('' = none)"),
    ParamSpec('search_samples', 100000, 'structure search on at most this many first '
              'samples', value_range=(100, 1_000_000_000)),
    ParamSpec('max_points', 4096, 'SDP: most blocks of sorted samples the smoother runs over',
              value_range=(10, 10_000_000)),
    ParamSpec('timing_tolerance', DEFAULT_TOLERANCE, 'largest allowed deviation of a sample '
              'period from the median, as a fraction', value_range=(0.01, 0.49)),
]


#: values of the ``part`` parameter
PARTS = ('auto', 'whole', 'main')


class IdentifyError(RuntimeError):
    """Identification failed for a reason the user must act on."""


def _validate(v: Values) -> Optional[str]:
    if not v['bag']:
        return 'bag is required: identify --ros-args -p bag:=<folder or file>'
    from sma_control.ident.model_kinds import MODELS
    if v['model'] not in MODELS:
        return f'model must be one of {list(MODELS)}, got {v["model"]!r}'
    if v['validation_bag'] and os.path.abspath(v['validation_bag']) == os.path.abspath(v['bag']):
        return ('validation_bag is the bag itself: a model is validated on a recording it was '
                'not fitted on')
    if any(c in v['comment'] for c in '\r\n'):
        return 'comment must be a single line (no line breaks)'
    if v['part'] not in PARTS:
        return f"part must be one of {', '.join(PARTS)}, got {v['part']!r}"
    return (validate_poles(v['poles']) or _options(v).validate()
            or _hysteresis_options(v).validate())


def _options(v: Values) -> Options:
    from sma_control.ident.pipeline import Options
    return Options(structure_min=tuple(v['structure_min']),
                   structure_max=tuple(v['structure_max']), normalize=bool(v['normalize']),
                   input=v['input'], a1_order=int(v['a1_order']),
                   search_samples=int(v['search_samples']), max_points=int(v['max_points']))


def _hysteresis_options(v: Values) -> HysteresisOptions:
    from sma_control.ident.hysteresis_fit import HysteresisOptions
    return HysteresisOptions(intervals=int(v['hysteresis_intervals']),
                             max_fit_samples=int(v['hysteresis_max_samples']))


class IdentifyNode(Node):
    """Holds the parameters; ``run`` does the work once."""

    def __init__(self) -> None:
        super().__init__('identify')
        self.params = ParameterSet(self, SPECS, _validate, lambda _v: None)

    # -- checks before any work -------------------------------------------------------
    def _check_outputs(self) -> None:
        """Every output path, before the bag is read: usable, free, apart from each other."""
        from sma_control.ident.report import FILES
        v = self.params.values
        check_outputs(v['output'], v['report'], FILES, v['overwrite'])

    def _service_client(self) -> Optional[ParameterPusher]:
        target = self.params.values['apply_to']
        return ParameterPusher(self, target) if target else None

    # -- the work --------------------------------------------------------------------
    def _read(self, path: str, what: str = 'bag'):
        v = self.params.values
        currents = [v['current_topic']]
        if v['current_topic'] == 'current':
            currents.append('current_command')
        try:
            bag = read_bag(path, v['force_topic'], currents)
            aligned = align(bag.force.stamp_ns, bag.force.value, bag.current.log_ns,
                            bag.current.value, v['timing_tolerance'])
        except (BagError, AlignmentError) as exc:
            if what == 'bag':
                raise
            raise IdentifyError(f'{what} {path}: {exc}') from None
        return bag, self._part(path, what, aligned)

    def _part(self, path: str, what: str, aligned):
        """Return the samples ``part`` asks for (an excite design:=auto bag's main sequence)."""
        part = self.params.values['part']
        if part == 'whole':
            return aligned
        from sma_control.ident.excite_record import main_part, read_record, RecordError
        try:
            record = read_record(path)
            if record is None or record.staircase_samples == 0:
                if part == 'main':
                    raise RecordError('it has no excite staircase record (part:=main is for bags '
                                      'of excite -p design:=auto; use part:=whole)')
                return aligned
            return main_part(aligned, record)
        except RecordError as exc:
            raise IdentifyError(f'{what} {path}: {exc}') from None

    def run(self) -> int:
        """Identify, validate, print, write, apply; raise IdentifyError with the reason."""
        from sma_control.ident.model_kinds import compare
        v = self.params.values
        self._check_outputs()
        client = self._service_client()
        bag, aligned = self._read(v['bag'])
        notes = bag.notes + aligned.notes
        second = None
        if v['validation_bag']:
            vbag, valigned = self._read(v['validation_bag'], 'validation_bag')
            if abs(valigned.period - aligned.period) > v['timing_tolerance'] * aligned.period:
                raise IdentifyError(
                    f'validation_bag {vbag.path} is sampled at {1 / valigned.period:.6g} Hz, '
                    f'the bag at {1 / aligned.period:.6g} Hz: a model runs at one rate')
            notes += [f'validation bag: {n}' for n in vbag.notes + valigned.notes]
            second = (valigned.force, valigned.current, os.path.abspath(vbag.path))
        comp = compare(aligned.force, aligned.current, aligned.period, v['model'], _options(v),
                       _hysteresis_options(v), second)
        if comp.ident is not None:
            notes += comp.ident.notes
            comp.ident.notes[:] = notes
        if comp.hysteresis is not None:
            notes += comp.hysteresis.notes
        notes += comp.notes
        self._print(comp, bag.path, aligned, notes)
        provenance = {
            'bag': os.path.abspath(bag.path), 'storage': bag.storage,
            'force_topic': bag.force.topic, 'current_topic': bag.current.topic,
            'timing': {'jitter': aligned.jitter, 'held': aligned.held,
                       'dropped_leading': aligned.dropped, 'start_ns': aligned.start_ns},
        }
        params = dict(comp.written.model.parameters)
        params['poles'] = [float(p) for p in v['poles']]
        law = FILE_OPTIONS[comp.written.model.kind]   # e.g. the hysteresis feedforward
        params.update(law)
        with NewFiles(v['overwrite'], prefix='.identify_') as files:
            if v['report']:     # first: it creates the folder, which may hold the output
                names = self._write_report(files, comp, provenance, aligned, notes)
            if v['output']:
                files.text(v['output'], params_text(
                    params, self._comments(comp, provenance, aligned, notes)))
            files.commit()     # every file, or (a name taken meanwhile) none
        if v['output']:
            print(f'wrote {v["output"]}')
        if v['report']:
            self._remove_stale(names)
            print(f'wrote report {v["report"]}/ ({", ".join(names)})')
        if client is not None:
            print(client.push({k: p for k, p in params.items()
                               if k.startswith('model.') or k in law}, 'model'))
        return 0

    def _comments(self, comp: Comparison, prov: Dict[str, object], aligned,
                  notes: List[str]) -> List[str]:
        comment = self.params.values['comment']
        lines = [comment] if comment else []
        lines += [
            'Controller parameters written by sma_control identify; load with',
            '  controller --ros-args --params-file <this file>',
            f'bag: {prov["bag"]} ({prov["storage"]})',
            f'topics: {prov["force_topic"]} (force), {prov["current_topic"]} (current)',
            f'samples: {len(aligned.force)}, sampling time {aligned.period:.6g} s '
            f'({1 / aligned.period:.6g} Hz); the controller must run at this rate',
        ]
        if comp.chosen == 'hysteresis':
            lines += _hysteresis_lines(comp.hysteresis)
        else:
            lines += _tvp_comments(comp.ident, comp.chosen)
        lines.append(_validation_line(comp))
        if self.params.values['model'] == 'auto':
            lines.append('model: auto, validation R_T^2 of each kind: ' + ', '.join(
                f'{k} {_rt2(r.validation_rt2)}' for k, r in comp.results.items()))
        lines += [f'note: {n}' for n in notes]
        return lines

    def _print(self, comp: Comparison, path: str, aligned, notes: List[str]) -> None:
        print(f'identify: {path}: {len(aligned.force)} samples at {1 / aligned.period:.6g} Hz')
        for n in notes:
            print(f'  note: {n}')
        requested = self.params.values['model']
        if comp.ident is not None:
            _print_tvp(comp.ident, requested)
        if comp.hysteresis is not None:
            print('\n' + '\n'.join(_hysteresis_lines(comp.hysteresis)))
            if comp.hysteresis.grid_scan:
                print('  grid (held-out R_T^2 of the last 25 %): ' + ', '.join(
                    f'{n}: {_rt2(r)}' for n, r in comp.hysteresis.grid_scan))
        print(f'\n{_validation_header(comp)}')
        print('  model        R_T^2 fit (whole bag)   R_T^2 validation')
        for kind, res in comp.results.items():
            print(f'  {kind:<12} {_rt2(res.fit_rt2):<23} {_rt2(res.validation_rt2)}')
        why = 'best validation R_T^2' if requested == 'auto' else 'as requested'
        print(f'writing model = {comp.chosen} ({why})')

    def _write_report(self, files: NewFiles, comp: Comparison, prov, aligned,
                      notes: List[str]) -> List[str]:
        """Write the report's files into a folder staged in ``files``; return their names."""
        from sma_control.ident import report as report_mod
        from sma_control.ident.structure_search import format_table
        data = report_mod.summary(comp, prov, len(aligned.force), aligned.period, notes)
        if comp.ident is not None:
            data['table_text'] = {n: format_table(f.search) for n, f in comp.ident.fits.items()}
        names = report_mod.report_files(comp)
        tmp = files.folder(self.params.values['report'], names)
        report_mod.write_json(os.path.join(tmp, report_mod.SUMMARY), data)
        if comp.ident is not None:
            report_mod.write_sdp_csv(os.path.join(tmp, report_mod.SDP_CSV), comp.ident.fit)
        report_mod.plot_all(tmp, comp, aligned.t, aligned.force, aligned.current,
                            aligned.period)
        return names

    def _remove_stale(self, names: List[str]) -> None:
        """Remove the files of an earlier report (overwrite:=true) that this one has not."""
        from sma_control.ident.report import FILES
        folder = self.params.values['report']
        for name in set(FILES) - set(names):
            if os.path.isfile(os.path.join(folder, name)):
                os.remove(os.path.join(folder, name))


def _rt2(value: float) -> str:
    return f'{value:.4f}' if value == value else 'undefined, it diverges,'


def _tvp_comments(ident: Identification, which: str) -> List[str]:
    fit = ident.fit
    lines = [
        ident.input_choice() or f'input: {fit.input}',
        f'units: y = (F - force_offset)/force_scale [N], v = (I - current_offset)/'
        f'current_scale [A], u = {"v^2" if fit.input == "current_squared" else "v"}',
    ]
    if which == 'linear':
        lines.append(f'model: linear {{1,1,1}} SRIV, R_T^2 = {fit.linear.rt2:.4f} '
                     f'(simulation), {fit.linear_rt2_one_step:.4f} (one step ahead)')
    else:
        lines.append(f'model: TVP a1(chi) = {" + ".join(_terms(fit.tvp.a1))}, '
                     f'chi = sqrt(y), R_T^2 = {fit.tvp_rt2_sim:.4f} (simulation), '
                     f'{fit.tvp_rt2_one_step:.4f} (one step ahead)')
        lines.append(f'       linear {{1,1,1}} for comparison: R_T^2 = '
                     f'{fit.linear.rt2:.4f} (simulation)')
        warning = ident.static_warning()
        if warning:
            lines.append(f'warning: {warning}')
    for name, other in ident.fits.items():
        if name != fit.input:
            lines.append(f'other input {name}: TVP R_T^2 = {_rt2(other.tvp_rt2_sim)} '
                         f'(simulation)')
    return lines


def _print_tvp(ident: Identification, requested: str) -> None:
    from sma_control.ident.structure_search import format_table
    for name, fit in ident.fits.items():
        print(f'\ninput = {name}: ranked structures (SRIV, {fit.search_samples} samples)')
        print(format_table(fit.search, top=10))
        print(f'  linear {{1,1,1}}: a1 = {fit.linear.model.a[1]:.6g}, '
              f'b1 = {fit.linear.model.b[0]:.6g}, R_T^2 = {fit.linear.rt2:.4f} '
              f'(simulation), {fit.linear_rt2_one_step:.4f} (one step ahead)')
        print(f'  TVP: a1(chi) = {" + ".join(_terms(fit.tvp.a1))}, b1 = {fit.tvp.b1:.6g}, '
              f'R_T^2 = {_rt2(fit.tvp_rt2_sim)} (simulation), '
              f'{fit.tvp_rt2_one_step:.4f} (one step ahead); SDP NVR = {fit.sdp.nvr:.3g}')
    warning = ident.static_warning()
    if warning and requested in ('tvp', 'auto'):
        print(f'\nwarning: {warning}')
    if ident.input_choice():
        print(f'\n{ident.input_choice()}')
    elif len(ident.fits) > 1:
        better = max(ident.fits, key=lambda k: _finite_or_worst(ident.fits[k].tvp_rt2_sim))
        print(f'\nbetter input (TVP R_T^2 in simulation): {better}; writing input = '
              f'{ident.options.input} as requested')


def _hysteresis_lines(fit: HysteresisFit) -> List[str]:
    m = fit.model
    active = sum(w > 0.0 for w in m.weights)
    return [f'model: hysteresis, Preisach on {m.intervals} intervals of theta in '
            f'[{m.thresholds[0]:.4g}, {m.thresholds[-1]:.4g}] ({active} of {len(m.weights)} '
            f'relay cells weighted), tau = {m.tau:.4g} s, w0 = {m.force_offset:.4g} N, '
            f'p = (I / {m.current_scale:.4g} A)^2, R_T^2 = {fit.rt2:.4f} (simulation from rest)'
            + (f', fitted on every {fit.decimation}th sample' if fit.decimation > 1 else '')]


def _validation_header(comp: Comparison) -> str:
    val = comp.validation
    if val.held_out:
        return (f'validation: the last {val.samples} samples held out (models fitted on the '
                f'first {val.start}, simulated from the first sample; the written model is '
                f'then fitted on all samples)')
    return (f'validation: {val.bag}, {val.samples} samples (models fitted on the whole bag, '
            f'simulated from its first sample)')


def _validation_line(comp: Comparison) -> str:
    val = comp.validation
    where = (f'the last {val.samples} samples held out of the fit' if val.held_out
             else f'{val.bag} ({val.samples} samples)')
    return f'validation: R_T^2 = {_rt2(comp.written.validation_rt2)} on {where}'


def _terms(coeffs) -> List[str]:
    return [f'{c:.6g}' + (f'*chi^{i}' if i > 1 else '*chi' if i == 1 else '')
            for i, c in enumerate(coeffs)]


def run(args: Optional[List[str]] = None) -> int:
    """Parse ROS arguments, run once, return the exit status."""
    argv = sys.argv if args is None else args
    node = None
    try:
        init_ros(argv)
        node = IdentifyNode()
        return node.run()
    except ConfigurationError as exc:
        cli.print_error(str(exc), 'identify')
        return 2
    except (IdentifyError, ApplyError, OutputError, BagError, AlignmentError, DataError) as exc:
        cli.print_error(str(exc), 'identify')
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main() -> None:
    """Console entry point: ``--help``, or one identification."""
    cli.exit_on_help(__name__)
    sys.exit(run())


def _finite_or_worst(value: float) -> float:
    """Rank an undefined (diverging) R_T^2 below every finite one."""
    return value if math.isfinite(value) else -math.inf
