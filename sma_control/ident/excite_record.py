"""
What ``excite`` ran, stored in the bag's ``metadata.yaml`` ``custom_data``, and read back.

A ``design:=auto`` bag holds two experiments one after the other: the
staircase that probed the wire, then the main sequence designed from it.
The record says which samples are which (``main_start_ns``: the stamp of the
force sample the first main command answers, the first sample of the main
part), what the staircase found and what the main sequence was, so that
``identify`` (or anyone) can fit on the whole bag or on the main part only
and a report can say how the experiment was chosen.

``custom_data`` is a map of strings (rosbag2's, written by rosbags'
``Writer.set_custom_data``); every value here is JSON text (plain text for
``design`` and ``error``) under a key ``excite.<field>``, so the file stays
readable with ``ros2 bag info`` and any YAML reader.
"""
from dataclasses import asdict, dataclass, field, fields, replace
import json
import math
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import numpy as np
import yaml

from sma_control.ident.align import Aligned

PREFIX = 'excite.'
DESIGNS = ('prs', 'auto')
_TEXT = ('design', 'error')     # stored as they are; every other field as JSON


class RecordError(ValueError):
    """The bag's excite record is unreadable or inconsistent; the message says why."""


@dataclass(frozen=True)
class ExciteRecord:
    """One excite run: the design, how many samples each part has, what was found."""

    design: str = 'prs'                    # 'prs' | 'auto'
    samples: int = 0                       # main-sequence commands
    staircase_samples: int = 0             # staircase commands before it (0: no staircase)
    main_start_ns: Optional[int] = None    # stamp [ns] of the first main-part force sample
    sample_rate: float = 0.0               # Hz
    levels: Tuple[float, ...] = ()         # A, main sequence
    hold_min: float = 0.0                  # s, main sequence
    hold_max: float = 0.0                  # s, main sequence
    seed: int = 0
    staircase: Dict[str, Any] = field(default_factory=dict)   # steps, hold [s], max_current [A]
    findings: Dict[str, Any] = field(default_factory=dict)    # StaircaseFindings.as_dict()
    error: str = ''                        # why the run stopped before the main part

    def custom_data(self) -> Dict[str, str]:
        """Return the ``custom_data`` entries (string keys, JSON string values)."""
        out = {}
        for key, value in asdict(self).items():
            if isinstance(value, tuple):
                value = list(value)
            text = value if key in _TEXT else json.dumps(value, allow_nan=False)
            out[PREFIX + key] = text
        return out

    @classmethod
    def from_custom_data(cls, data: Dict[str, str]) -> 'ExciteRecord':
        """Parse the ``excite.*`` entries; raise RecordError on a malformed one."""
        known = {f.name for f in fields(cls)}
        values: Dict[str, Any] = {}
        for key, text in data.items():
            if not key.startswith(PREFIX) or key[len(PREFIX):] not in known:
                continue
            name = key[len(PREFIX):]
            try:
                values[name] = str(text) if name in _TEXT else json.loads(text)
            except (TypeError, ValueError) as exc:
                raise RecordError(f'custom_data {key}: not JSON ({exc}): {text!r}') from None
        if 'levels' in values:
            values['levels'] = tuple(values['levels'])
        record = replace(cls(), **values)
        if record.design not in DESIGNS:
            raise RecordError(f'custom_data {PREFIX}design is {record.design!r}, expected one '
                              f'of {list(DESIGNS)}')
        return record


def _metadata_file(bag: str) -> Path:
    p = Path(bag)
    return p / 'metadata.yaml' if p.is_dir() else p.parent / 'metadata.yaml'


def read_record(bag: str) -> Optional[ExciteRecord]:
    """Return the excite record of a bag (folder or storage file), None if it has none."""
    meta = _metadata_file(bag)
    if not meta.is_file():
        return None
    try:
        info = yaml.safe_load(meta.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise RecordError(f'cannot read {meta}: {exc}') from None
    custom = (info.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
    if not any(str(k).startswith(PREFIX) for k in custom):
        return None
    return ExciteRecord.from_custom_data({str(k): v for k, v in custom.items()})


def main_start_index(aligned: Aligned, record: Optional[ExciteRecord]) -> int:
    """Index of the first main-part sample in ``aligned`` (0 without a staircase)."""
    if record is None or record.staircase_samples == 0:
        return 0
    if record.main_start_ns is None:
        raise RecordError(f'the bag has no main part: excite stopped during the staircase '
                          f'({record.error or "no reason recorded"})')
    offset = (record.main_start_ns - aligned.start_ns) * 1e-9
    k = int(np.searchsorted(aligned.t, offset - 0.5 * aligned.period))
    if offset < -0.5 * aligned.period or k >= len(aligned.t) or not math.isclose(
            aligned.t[k], offset, abs_tol=0.5 * aligned.period):
        raise RecordError(
            f'the main part starts at {record.main_start_ns * 1e-9:.3f} s, which is not a '
            f'force sample of this bag ({aligned.start_ns * 1e-9:.3f}-'
            f'{aligned.start_ns * 1e-9 + aligned.t[-1]:.3f} s)')
    return k


def main_part(aligned: Aligned, record: Optional[ExciteRecord]) -> Aligned:
    """Return the main sequence's samples only (all of them for a bag without a staircase)."""
    k = main_start_index(aligned, record)
    if k == 0:
        return aligned
    notes = list(aligned.notes) + [f'main part only: the {k} staircase samples before it are '
                                   f'left out']
    return replace(aligned, t=aligned.t[k:] - aligned.t[k], force=aligned.force[k:],
                   current=aligned.current[k:],
                   start_ns=aligned.start_ns + int(round(aligned.t[k] * 1e9)), notes=notes)
