"""
The shipped layouts name only topics and fields that the nodes publish.

Foxglove's layout (``layouts/sma_control.foxglove.json``) is checked against
the channels ``view`` serves (``view_channels.CHANNELS``: the topic table of
``rosutil/topics.py``, each with the JSON schema of its messages, ``~/state``
by ``STATE_FIELDS``); PlotJuggler's (``layouts/sma_control.plotjuggler.xml``)
against the ROS message types of the same topics, as PlotJuggler names a
bag's series (``/force/wrench/force/z``), and each of its named ``~/state``
series against the column that field has in ``STATE_FIELDS``.  Both are
installed under ``share/sma_control/layouts``.
"""
import filecmp
import importlib
import json
import os
import re
from typing import Dict, List, Tuple
from xml.etree import ElementTree

from ament_index_python.packages import get_package_share_directory

from sma_control.core.supervisor import STATE_FIELDS
from sma_control.nodes.view_channels import CHANNELS, schema_paths, STATE_TOPIC
from sma_control.rosutil import topics

HERE = os.path.dirname(os.path.abspath(__file__))
LAYOUTS = os.path.join(os.path.dirname(HERE), 'layouts')
FOXGLOVE = 'sma_control.foxglove.json'
PLOTJUGGLER = 'sma_control.plotjuggler.xml'
#: what each layout shows (issue 21): a panel whose title has the word, with these series
PANELS = {
    'force': {'force', 'reference'},
    'current': {'command', 'applied current'},
    'gains': {'kp', 'ki'},
    'scheduling': {'chi', 'a1', 'theta'},
}
CHANNEL = {c.channel: c for c in CHANNELS}
#: the labels of the series of mirrored ROS messages (their fields are named data or z)
MIRRORED_LABELS = {'/reference.data': 'reference', '/current_command.data': 'command',
                   '/current.data': 'applied current', '/force.wrench.force.z': 'force'}


def _foxglove() -> dict:
    with open(os.path.join(LAYOUTS, FOXGLOVE)) as f:
        return json.load(f)


def _split_path(value: str) -> Tuple[str, str]:
    """Split a Foxglove message path into its channel and its field path."""
    for channel in sorted(CHANNEL, key=len, reverse=True):
        if value.startswith(channel + '.'):
            return channel, value[len(channel) + 1:]
    raise AssertionError(f'{value!r} names no channel of the view: {sorted(CHANNEL)}')


def _plots() -> Dict[str, List[dict]]:
    return {cfg['title']: cfg['paths'] for key, cfg in _foxglove()['configById'].items()
            if key.startswith('Plot!')}


def test_the_layouts_are_installed():
    share = os.path.join(get_package_share_directory('sma_control'), 'layouts')
    for name in (FOXGLOVE, PLOTJUGGLER):
        assert filecmp.cmp(os.path.join(LAYOUTS, name), os.path.join(share, name),
                           shallow=False), f'{name}: rebuild (tools/setup.sh)'


def test_every_foxglove_series_is_a_field_the_view_serves():
    plots = _plots()
    assert plots
    for title, paths in plots.items():
        for series in paths:
            channel, field = _split_path(series['value'])
            assert field in schema_paths(CHANNEL[channel].schema), (title, series['value'])
            # named by what it is: a ROS message's field by its meaning, a state field by name
            name = field.rsplit('.', 1)[-1]
            if channel == '/' + STATE_TOPIC:
                assert series['label'].split(' ')[0] == name, series
            else:
                assert series['label'] == MIRRORED_LABELS[series['value']], series
            if channel == '/' + STATE_TOPIC:
                assert name in STATE_FIELDS, series


def test_the_foxglove_layout_has_the_panels_of_the_issue():
    plots = _plots()
    for word, labels in PANELS.items():
        panel = [paths for title, paths in plots.items() if word in title]
        assert panel, f'no panel about {word}: {list(plots)}'
        shown = {s['label'].split(' (')[0] for s in panel[0]}
        assert labels <= shown, (word, shown)
    diagnostics = [cfg for key, cfg in _foxglove()['configById'].items()
                   if key.startswith('Diagnostic')]
    assert len(diagnostics) == 2
    for cfg in diagnostics:
        assert CHANNEL[cfg['topicToRender']].ros_topic == topics.DIAGNOSTICS


def test_the_foxglove_layout_tree_places_every_panel_once():
    doc = _foxglove()

    def leaves(node):
        if isinstance(node, str):
            return [node]
        return leaves(node['first']) + leaves(node['second'])
    placed = leaves(doc['layout'])
    assert sorted(placed) == sorted(doc['configById'])


def _plotjuggler():
    return ElementTree.parse(os.path.join(LAYOUTS, PLOTJUGGLER)).getroot()


def _ros_fields(msg_type: type, path: List[str]) -> bool:
    """Return True if ``path`` (PlotJuggler's /-separated parts) is a numeric leaf of the type."""
    fields = msg_type.get_fields_and_field_types()
    head, rest = path[0], path[1:]
    if head not in fields:
        return False
    kind = fields[head]
    if not rest:
        return kind in ('double', 'float', 'int32', 'uint32', 'int8', 'uint8', 'octet')
    package, name = kind.split('/')
    return _ros_fields(getattr(importlib.import_module(f'{package}.msg'), name), rest)


def test_every_plotjuggler_series_is_a_published_field():
    root = _plotjuggler()
    snippets = {s.get('name'): s.findtext('linked_source')
                for s in root.iter('snippet')}
    curves = [c.get('name') for c in root.iter('curve')]
    assert curves
    ros = {'/' + c.ros_topic.lstrip('/'): c.msg_type for c in CHANNELS}
    state = '/' + STATE_TOPIC
    for name in curves:
        if name in snippets:
            # a named ~/state series: the column of its field
            field = name.rsplit('/', 1)[-1]
            assert name == STATE_TOPIC + '/' + field and field in STATE_FIELDS, name
            assert snippets[name] == f'{state}/data[{STATE_FIELDS.index(field)}]', name
            continue
        topic = next((t for t in sorted(ros, key=len, reverse=True)
                      if name.startswith(t + '/')), None)
        assert topic is not None and topic != state, f'{name}: not a loop topic'
        assert _ros_fields(ros[topic], name[len(topic) + 1:].split('/')), name
    # every snippet is used, and each takes one column of ~/state
    assert set(snippets) <= set(curves)
    for source in snippets.values():
        assert re.fullmatch(re.escape(state) + r'/data\[\d+\]', source)


def test_the_plotjuggler_layout_has_the_panels_of_the_issue():
    areas = {a.get('name'): [c.get('name') for c in a.iter('curve')]
             for a in _plotjuggler().iter('DockArea')}
    wanted = {'force': {'/force/wrench/force/z', '/reference/data'},
              'current': {'/current_command/data', '/current/data'},
              'gains': {STATE_TOPIC + '/kp', STATE_TOPIC + '/ki'},
              'scheduling': {STATE_TOPIC + f'/{f}' for f in ('chi', 'a1', 'theta')}}
    for word, curves in wanted.items():
        area = [c for title, c in areas.items() if word in title]
        assert area and curves <= set(area[0]), (word, areas)
    splitter = next(_plotjuggler().iter('DockSplitter'))
    assert int(splitter.get('count')) == len(areas) == len(splitter.get('sizes').split(';'))
