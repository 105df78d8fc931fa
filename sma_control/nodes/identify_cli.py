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
are ``sma_control.ident.model_fits``'s.

The work itself is ``sma_control.ident.identify_bag``'s, the text it prints
``ident.report``'s and the file's provenance ``ident.param_file``'s: this
module translates parameters to options and results to files.  The fitting
modules (scipy) are imported when the work starts, not with this module, so
``identify --help`` answers at once.
"""
from __future__ import annotations

import os
from typing import Optional, TYPE_CHECKING


from sma_control.core.gains import PAPER_POLES, validate_poles
from sma_control.ident.align import AlignmentError, DEFAULT_TOLERANCE
from sma_control.ident.bag_io import BagError
from sma_control.ident.data import DataError
from sma_control.output_files import check_outputs, NewFiles, OutputError
from sma_control.rosutil.apply_params import ApplyError, ParameterPusher
from sma_control.rosutil.params import ParamSpec, Values
from sma_control.rosutil.runner import main_once_for, OneShotNode

if TYPE_CHECKING:
    from sma_control.ident.identify_bag import IdentifyOptions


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
    ParamSpec('poles', list(PAPER_POLES), 'closed-loop poles written to output (each in (0, 1))'),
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


def _options(v: Values) -> IdentifyOptions:
    from sma_control.ident.hysteresis_fit import HysteresisOptions
    from sma_control.ident.identify_bag import IdentifyOptions
    from sma_control.ident.pipeline import Options
    fit = Options(structure_min=tuple(v['structure_min']),
                  structure_max=tuple(v['structure_max']), normalize=bool(v['normalize']),
                  input=v['input'], a1_order=int(v['a1_order']),
                  search_samples=int(v['search_samples']), max_points=int(v['max_points']))
    hysteresis = HysteresisOptions(intervals=int(v['hysteresis_intervals']),
                                   max_fit_samples=int(v['hysteresis_max_samples']))
    return IdentifyOptions(model=v['model'], part=v['part'], validation_bag=v['validation_bag'],
                           force_topic=v['force_topic'], current_topic=v['current_topic'],
                           timing_tolerance=float(v['timing_tolerance']), fit=fit,
                           hysteresis=hysteresis)


def _validate(v: Values) -> Optional[str]:
    if not v['bag']:
        return 'bag is required: identify --ros-args -p bag:=<folder or file>'
    if any(c in v['comment'] for c in '\r\n'):
        return 'comment must be a single line (no line breaks)'
    from sma_control.ident.identify_bag import validate_request
    return validate_poles(v['poles']) or validate_request(v['bag'], _options(v))


class IdentifyNode(OneShotNode):
    """Holds the parameters; ``run`` does the work once."""

    def __init__(self) -> None:
        super().__init__('identify', SPECS, _validate)

    def run(self) -> int:
        """Identify, print, write, apply; the errors of ``ERRORS`` say why not."""
        from sma_control.ident import report
        from sma_control.ident.identify_bag import identify_bag
        from sma_control.ident.param_file import params_text
        v = self.params.values
        # every output path before the bag is read: usable, free, apart from each other
        check_outputs(v['output'], v['report'], report.FILES, v['overwrite'])
        pusher = ParameterPusher(self, v['apply_to']) if v['apply_to'] else None
        result = identify_bag(v['bag'], _options(v))
        print('\n'.join(report.console_lines(result)))
        with NewFiles(v['overwrite'], prefix='.identify_') as files:
            if v['report']:     # first: it creates the folder, which may hold the output
                names = report.report_files(result.comparison)
                report.write_report(files.folder(v['report'], names), result)
            if v['output']:
                comments = report.identify_comments(result, v['comment'])
                files.text(v['output'],
                           params_text(result.file_parameters(v['poles']), comments))
            files.commit()     # every file, or (a name taken meanwhile) none
        if v['output']:
            print(f'wrote {v["output"]}')
        if v['report']:
            _remove_stale(v['report'], names, report.FILES)
            print(f'wrote report {v["report"]}/ ({", ".join(names)})')
        if pusher is not None:
            print(pusher.push(result.model_parameters(), 'model'))
        return 0


def _remove_stale(folder: str, names, every) -> None:
    """Remove the files of an earlier report (overwrite:=true) that this one has not."""
    for name in set(every) - set(names):
        if os.path.isfile(os.path.join(folder, name)):
            os.remove(os.path.join(folder, name))


#: what ends ``identify`` with status 1 (the data, a file or the controller refused)
ERRORS = (ApplyError, OutputError, BagError, AlignmentError, DataError)

main = main_once_for(IdentifyNode, ERRORS)
