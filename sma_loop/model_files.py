"""
The shipped controller files of the closed loops, and reading one (pure python, no rclpy).

Which params file a preset's controller kind runs with (``config/<prefix>_<kind>.yaml``,
installed into the package share; ``sma_control.core.parameters.read_controller_file``
reads one).  The ``demo``, ``tune``'s start, the in-process engine's
tests and the benches all take their controllers from here, without
loading ROS.
"""
import os
from typing import Mapping

from sma_control.rosutil.errors import ConfigurationError

PRESETS = ('paper_rig', 'flexinol_ht')
#: controller name -> (model file kind, use the deadband option)
CONTROLLERS = {
    'linear': ('linear', False),
    'gain_scheduled': ('tvp', False),
    'gain_scheduled_deadband': ('tvp', True),
    'hysteresis': ('hysteresis', False),
}
#: the name a preset's own model files start with: config/<prefix>_<kind>.yaml
PRESET_FILES = {'paper_rig': 'sim', 'flexinol_ht': 'flexinol'}


def installed_config(name: str) -> str:
    """Return the path of ``config/<name>`` in the installed package share."""
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('sma_control'), 'config', name)


def model_file(kind: str, preset: str, options: Mapping[str, object]) -> str:
    """
    Return the params file of model ``kind`` for ``preset`` (a preset's own file first).

    ``options[f'{kind}_file']``, if given, is the file.  A preset's own file is
    ``config/<PRESET_FILES[preset]>_<kind>.yaml``; the tvp and linear kinds
    fall back to paper_rig's (``config/sim_<kind>.yaml``, the linear PI of
    the comparisons), a hysteresis model is only ever the preset's own.
    """
    if options.get(f'{kind}_file'):
        return str(options[f'{kind}_file'])
    names = [f'{PRESET_FILES[preset]}_{kind}.yaml']
    if kind != 'hysteresis':
        names.append(f'sim_{kind}.yaml')
    for name in dict.fromkeys(names):
        path = installed_config(name)
        if os.path.isfile(path):
            return path
    raise ConfigurationError(f'no {kind} controller model for {preset}: config/{names[0]} '
                             'is not installed (colcon build?)')
