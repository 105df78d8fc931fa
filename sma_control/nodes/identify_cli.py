"""
``identify``: fit the wire's models to a bag and write the controller's parameter file.

A short-lived rclpy node, so its options are ROS parameters like every other
executable's (``--ros-args -p bag:=... -p output:=...``) and ``apply_to`` can
reach a running controller's parameter service.  Order of work, so that a
bad input writes nothing: check the parameters and every output path
(folder exists and is writable, names free unless ``overwrite``, output and
report apart), read and align the bag, fit, and only then write the
parameter file and the report under temporary names and give them their
final names all at once, each only if still free (``output_files``), then
push to the controller if asked.  Exit status: 0 on success, 1 when the data or the
controller refused, 2 for invalid parameters.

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

from sma_control.ident.align import DEFAULT_TOLERANCE, AlignmentError, align
from sma_control.ident.bag_io import BagError, read_bag
from sma_control.ident.data import DataError
from sma_control.ident.param_file import Value, model_parameters, params_text
from sma_control.output_files import check_outputs, NewFiles, OutputError
from sma_control.rosutil import cli
from sma_control.rosutil.apply_params import ApplyError, ParameterPusher
from sma_control.rosutil.params import ParameterSet, ParamSpec, Values
from sma_control.rosutil.runner import ConfigurationError, init_ros

if TYPE_CHECKING:
    from sma_control.ident.pipeline import Identification, Options

MODELS = ('tvp', 'linear')

PURPOSE = ('Fit the wire\'s linear and state-dependent (TVP) models to a rosbag2 bag '
           "of 'force' and 'current' (e.g. recorded by excite) and write the "
           "controller's parameter file, a report folder with summary.json and plots, "
           'and/or push the model to a running controller (apply_to). Runs once and '
           'exits: 0 done, 1 the data or the controller refused, 2 invalid parameters.')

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
    ParamSpec('model', 'tvp', "model written to output: 'tvp' (a1 depends on chi) or "
              "'linear' (first-order {1,1,1}, fixed gains)", constraints='tvp | linear'),
    ParamSpec('poles', [0.8, 0.8], 'closed-loop poles written to output (each in (0, 1))'),
    ParamSpec('output', '', "controller parameter file to write ('' = none)"),
    ParamSpec('report', '', "folder for summary.json, sdp_a1.csv and plots ('' = none)"),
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


class IdentifyError(RuntimeError):
    """Identification failed for a reason the user must act on."""


def _validate(v: Values) -> Optional[str]:
    if not v['bag']:
        return 'bag is required: identify --ros-args -p bag:=<folder or file>'
    if v['model'] not in MODELS:
        return f'model must be one of {list(MODELS)}, got {v["model"]!r}'
    if any(c in v['comment'] for c in '\r\n'):
        return 'comment must be a single line (no line breaks)'
    poles = v['poles']
    if len(poles) != 2 or not all(0.0 < p < 1.0 for p in poles):
        return f'poles must be two numbers in (0, 1), got {list(poles)}'
    return _options(v).validate()


def _options(v: Values) -> Options:
    from sma_control.ident.pipeline import Options
    return Options(structure_min=tuple(v['structure_min']),
                   structure_max=tuple(v['structure_max']), normalize=bool(v['normalize']),
                   input=v['input'], a1_order=int(v['a1_order']),
                   search_samples=int(v['search_samples']), max_points=int(v['max_points']))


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
    def run(self) -> int:
        """Identify, print, write, apply; raise IdentifyError with the reason on failure."""
        from sma_control.ident.pipeline import identify
        v = self.params.values
        self._check_outputs()
        client = self._service_client()
        currents = [v['current_topic']]
        if v['current_topic'] == 'current':
            currents.append('current_command')
        bag = read_bag(v['bag'], v['force_topic'], currents)
        aligned = align(bag.force.stamp_ns, bag.force.value, bag.current.log_ns,
                        bag.current.value, v['timing_tolerance'])
        ident = identify(aligned.force, aligned.current, aligned.period, _options(v))
        notes = bag.notes + aligned.notes + ident.notes
        ident.notes[:] = notes
        self._print(ident, bag.path)
        provenance = {
            'bag': os.path.abspath(bag.path), 'storage': bag.storage,
            'force_topic': bag.force.topic, 'current_topic': bag.current.topic,
            'timing': {'jitter': aligned.jitter, 'held': aligned.held,
                       'dropped_leading': aligned.dropped, 'start_ns': aligned.start_ns},
        }
        params = self._controller_parameters(ident)
        with NewFiles(v['overwrite'], prefix='.identify_') as files:
            if v['report']:     # first: it creates the folder, which may hold the output
                self._write_report(files, ident, provenance, aligned)
            if v['output']:
                files.text(v['output'], params_text(params, self._comments(ident, provenance)))
            files.commit()     # every file, or (a name taken meanwhile) none
        if v['output']:
            print(f'wrote {v["output"]}')
        if v['report']:
            print(f'wrote report {v["report"]}/')
        if client is not None:
            print(client.push({k: p for k, p in params.items() if k.startswith('model.')},
                              'model'))
        return 0

    def _model(self, ident: Identification):
        fit = ident.fit
        if self.params.values['model'] == 'linear':
            return fit.linear.model.b[0], (fit.linear.model.a[1],)
        return fit.tvp.b1, fit.tvp.a1

    def _controller_parameters(self, ident: Identification) -> Dict[str, Value]:
        b1, a1 = self._model(ident)
        params = model_parameters(b1, a1, ident.fit.scaling)
        params['poles'] = [float(p) for p in self.params.values['poles']]
        return params

    def _comments(self, ident: Identification, prov: Dict[str, object]) -> List[str]:
        fit = ident.fit
        which = self.params.values['model']
        comment = self.params.values['comment']
        lines = [comment] if comment else []
        lines += [
            'Controller parameters written by sma_control identify; load with',
            '  controller --ros-args --params-file <this file>',
            f'bag: {prov["bag"]} ({prov["storage"]})',
            f'topics: {prov["force_topic"]} (force), {prov["current_topic"]} (current)',
            f'samples: {ident.samples}, sampling time {ident.period:.6g} s '
            f'({1 / ident.period:.6g} Hz); the controller must run at this rate',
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
        lines += [f'note: {n}' for n in ident.notes]
        return lines

    def _print(self, ident: Identification, path: str) -> None:
        from sma_control.ident.structure_search import format_table
        print(f'identify: {path}: {ident.samples} samples at {1 / ident.period:.6g} Hz')
        for n in ident.notes:
            print(f'  note: {n}')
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
        if warning and self.params.values['model'] == 'tvp':
            print(f'\nwarning: {warning}')
        if ident.input_choice():
            print(f'\n{ident.input_choice()}')
        elif len(ident.fits) > 1:
            better = max(ident.fits, key=lambda k: _finite_or_worst(ident.fits[k].tvp_rt2_sim))
            print(f'\nbetter input (TVP R_T^2 in simulation): {better}; writing input = '
                  f'{ident.options.input} as requested')

    def _write_report(self, files: NewFiles, ident: Identification, prov, aligned) -> None:
        """Write the report's files into a folder staged in ``files``."""
        from sma_control.ident import report as report_mod
        from sma_control.ident.structure_search import format_table
        data = report_mod.summary(ident, prov, self.params.values['model'])
        data['table_text'] = {n: format_table(f.search) for n, f in ident.fits.items()}
        tmp = files.folder(self.params.values['report'], report_mod.FILES)
        report_mod.write_json(os.path.join(tmp, report_mod.SUMMARY), data)
        report_mod.write_sdp_csv(os.path.join(tmp, report_mod.SDP_CSV), ident.fit)
        report_mod.plot_all(tmp, ident, aligned.t, aligned.force, aligned.current)


def _rt2(value: float) -> str:
    return f'{value:.4f}' if value == value else 'undefined, it diverges,'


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
