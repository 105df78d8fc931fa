"""
The one small interface every rig driver implements.

A driver moves raw numbers: it reads the load-cell signal and writes the
current-driver command, both in its own units (volts, counts).  Units,
limits and safety are the node's business (``sma_hw.calibration``,
``sma_hw.safety``), so a new driver is short: subclass :class:`RigDriver`,
set ``NAME`` and an ``Options`` dataclass, put the file in
``sma_hw/drivers/`` and ``driver:=<NAME>`` finds it.

Each field of ``Options`` becomes the node parameter ``<NAME>.<field>``
(its default is the parameter's default, ``metadata['doc']`` its
description, ``metadata['unit']`` its unit if it has one), read when the
node is configured.
"""
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Dict, Tuple


class DriverError(RuntimeError):
    """A driver operation failed; the message says what and how to fix it."""


@dataclass(frozen=True)
class Reading:
    """One load-cell acquisition in the driver's units."""

    signal: float      # e.g. volts or ADC counts
    saturated: bool    # the converter sat at (or within a step of) a rail


@dataclass(frozen=True)
class NoOptions:
    """A driver without settings."""


class RigDriver(ABC):
    """Raw access to one rig: a load-cell input and a current-driver output."""

    #: the name users give as ``driver:=<NAME>``
    NAME: ClassVar[str] = ''
    #: units of (signal, command), for messages and diagnostics
    UNITS: ClassVar[Tuple[str, str]] = ('V', 'V')
    #: dataclass of settings; each field is the parameter ``<NAME>.<field>``
    Options: ClassVar[type] = NoOptions

    def __init__(self, options: object) -> None:
        self.options = options

    @abstractmethod
    def open(self) -> str:
        """Open and check the device, output the lowest command; return a one-line identity."""

    @abstractmethod
    def read(self) -> Reading:
        """Acquire one load-cell sample now."""

    @abstractmethod
    def quantize(self, command: float) -> float:
        """Return the command the device would really output for ``command`` (range, steps)."""

    @abstractmethod
    def write(self, command: float) -> float:
        """Output ``command`` now; return the value actually output."""

    @abstractmethod
    def close(self) -> None:
        """Release the device; safe to call more than once."""

    @property
    def command_step(self) -> float:
        """Smallest change of the output (its resolution) in command units."""
        return 0.0

    def stats(self) -> Dict[str, object]:
        """Return counters for /diagnostics (errors, retries, ...)."""
        return {}
