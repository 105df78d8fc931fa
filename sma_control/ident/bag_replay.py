"""
What ``play`` replays: a bag's chosen topics, in log-time order, with their timing.

Pure python over ``rosbags`` (no rclpy): the topics of a bag, the choice of
topics by name (``resolve_topic``: ``reference`` finds ``/ns/reference``), and
the raw CDR messages with the wall-clock offset at which each is due.  The
node publishes the raw bytes as they are: nothing is decoded or re-encoded,
so a replayed message is byte for byte the recorded one.
"""
from dataclasses import dataclass
from typing import Dict, Iterator, List, Sequence, Tuple

from sma_control.ident.bag_io import _READ_ERRORS, BagError, open_bag, resolve_topic


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: its name, message type and message count."""

    name: str
    msgtype: str
    count: int


def bag_topics(path: str) -> Dict[str, BagTopic]:
    """Return the bag's topics by name; BagError if the bag cannot be opened or is empty."""
    reader = open_bag(path)
    try:
        out: Dict[str, BagTopic] = {}
        for c in reader.connections:
            known = out.get(c.topic)
            out[c.topic] = BagTopic(c.topic, c.msgtype, c.msgcount + (known.count if known else 0))
    finally:
        reader.close()
    if not out:
        raise BagError(f'bag {path} is empty: it has no topics')
    return out


def listing(topics: Dict[str, BagTopic]) -> str:
    """Return ``topics in the bag: /a (type, n messages), ...`` for error messages."""
    return 'topics in the bag: ' + ', '.join(
        f'{t.name} ({t.msgtype}, {t.count} messages)' for t in sorted(
            topics.values(), key=lambda t: t.name))


def select_topics(topics: Dict[str, BagTopic], wanted: Sequence[str]) -> List[BagTopic]:
    """Return the topics ``wanted`` names (every topic if empty); BagError naming a missing one."""
    if not wanted:
        return sorted(topics.values(), key=lambda t: t.name)
    chosen: List[BagTopic] = []
    for name in wanted:
        found = resolve_topic(name, topics)
        if found is None:
            raise BagError(f'topic {name!r} is not in the bag; {listing(topics)}')
        if topics[found] not in chosen:
            chosen.append(topics[found])
    return chosen


def validate_rate(rate: float) -> str:
    """Return why ``rate`` cannot replay a bag, or ''."""
    if not rate > 0.0 or rate != rate or rate == float('inf'):
        return f'rate must be a finite number > 0 (1.0 = as recorded), not {rate}'
    return ''


def messages(path: str, topics: Sequence[str]) -> Iterator[Tuple[str, int, bytes]]:
    """Yield ``(topic, log time [ns], raw CDR)`` of ``topics`` in log-time order; BagError."""
    reader = open_bag(path)
    try:
        conns = [c for c in reader.connections if c.topic in set(topics)]
        try:
            for conn, timestamp, raw in reader.messages(connections=conns):
                yield conn.topic, timestamp, bytes(raw)
        except _READ_ERRORS as exc:
            raise BagError(f'cannot read bag {path} (truncated or corrupt?): '
                           f'{type(exc).__name__}: {exc}') from None
    finally:
        reader.close()


def due(log_ns: int, first_ns: int, rate: float) -> float:
    """Return the seconds after the start of a pass at which a message is due."""
    return (log_ns - first_ns) * 1e-9 / rate
