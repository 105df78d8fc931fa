"""
A whole law file that arrives one entry at a time (``ros2 param load``): held until complete.

``ros2 param load`` sends a file's entries in one ``SetParameters`` request, and
rclpy sets each entry as its own atomic change, in file order.  Applied entry by
entry, the controller would run, between two entries, a law mixed from two files:
across a change of ``model.kind``, the new kind's entries on the old kind's law.
Every parameter file the package ships or writes states ``model.kind`` first and
holds the whole law of its kind (``parameters.law_entries``).  A ``model.kind``
set on its own therefore opens a ``StagedLoad``: the entries that follow are held
(the law in use and the parameters stay as they are) until every entry of that
kind's law has arrived, and are then set together, atomically, so the controller
ends in exactly that file's law, or, refused, changes nothing.  No ROS here: the
node holds whatever it is given (its rclpy ``Parameter`` objects).
"""
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Tuple

from sma_control.core.parameters import law_entries


@dataclass
class StagedLoad:
    """The entries of one law file of ``kind`` received so far, in arrival order."""

    kind: str
    held: Dict[str, Any] = field(default_factory=dict)

    def missing(self) -> Tuple[str, ...]:
        """Return the entries of the kind's whole law not received yet."""
        return tuple(n for n in law_entries(self.kind) if n not in self.held)

    def repeats(self, name: str) -> bool:
        """Tell whether ``name`` was already received (a second value: not one file)."""
        return name in self.held

    def hold(self, name: str, item: Any) -> bool:
        """Hold ``item`` for ``name``; return whether the law is now complete."""
        self.held[name] = item
        return not self.missing()

    def items(self) -> List[Any]:
        """Return everything held, in arrival order (what is set together)."""
        return list(self.held.values())


def opening_note(kind: str, missing: Iterable[str]) -> str:
    """Return the log line for a ``model.kind`` set on its own (a file load begins)."""
    return (f'model.kind {kind} set on its own (ros2 param load of a law file?): holding it '
            f"and the entries that follow until the whole {kind} law is there "
            f"({', '.join(missing)} still missing), then setting them together; the law "
            f'in use is unchanged meanwhile')


def abandoned_note(load: StagedLoad, why: str) -> str:
    """Return the log line for a held file given up (nothing of it was applied)."""
    return (f'the {load.kind} law held since model.kind ({len(load.held)} entries) was '
            f"dropped, nothing of it applied: {why}; still missing were "
            f"{', '.join(load.missing())}. Set a law whole: ros2 param load of a file "
            f'holding all of it, or one set_parameters_atomically call')
