"""
``reindex``: make a bag whose recorder died whole again, as ``ros2 bag reindex`` does.

A recorder killed outright (SIGKILL, an OOM kill, a power cut) leaves its
bag folder without ``metadata.yaml`` and its MCAP file without summary and
footer.  ``identify`` reads such a bag as it is; other tools (``ros2 bag
info``, rosbags' ``Reader``) need it whole.  This tool writes a new
``metadata.yaml`` from what the storage files hold and never changes a
recorded file: an MCAP file without footer gets a whole copy of its complete
chunks beside it (``<name>.reindexed.mcap``), which the new ``metadata.yaml``
lists.  An existing ``metadata.yaml`` is kept as ``metadata.yaml.orig``.

A short-lived rclpy node like ``identify``, so its option is a ROS parameter
(``--ros-args -p bag:=FOLDER``).  The work is ``sma_control.ident.bag_recovery``'s.
Exit status: 0 done, 1 nothing readable or the folder refused, 2 invalid
parameters.
"""
from typing import Optional

from sma_control.ident.bag_recovery import RecoveryError
from sma_control.rosutil.params import ParamSpec, Values
from sma_control.rosutil.runner import main_once_for, OneShotNode

PURPOSE = ('Make a rosbag2 bag whose recorder died (no metadata.yaml, an MCAP file '
           'without summary or footer) whole again, as ros2 bag reindex does: write '
           'metadata.yaml from what the storage files hold, up to the last complete '
           'chunk. A recorded file is never changed: an MCAP file without footer gets a '
           'whole copy <name>.reindexed.mcap beside it, which metadata.yaml lists. Runs '
           'once and exits: 0 done, 1 nothing readable, 2 invalid parameters.')

SPECS = [
    ParamSpec('bag', '', 'the bag folder to reindex (the folder that holds the .mcap or '
              '.db3 file)', read_only=True),
]


def _validate(v: Values) -> Optional[str]:
    return None if v['bag'] else 'bag is required: -p bag:=FOLDER'


class ReindexNode(OneShotNode):
    """Holds the parameter; ``run`` reindexes once."""

    def __init__(self) -> None:
        super().__init__('reindex', SPECS, _validate)

    def run(self) -> int:
        """Reindex the folder and say what was written."""
        from sma_control.ident.bag_recovery import reindex
        result = reindex(self.params.values['bag'])
        for note in result.notes:
            print(f'note: {note}')
        print(f'reindexed {result.folder}: {result.messages} messages over '
              f'{result.duration_s:.1f} s in {", ".join(result.files)}; wrote '
              f'{", ".join(result.written)}')
        return 0


main = main_once_for(ReindexNode, (RecoveryError,))
