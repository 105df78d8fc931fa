"""
A progress bar on the console for work that takes more than a second.

Drawn on stderr.  On a terminal the bar is one line rewritten in place; in
a log (not a terminal) it is a line at each tenth of the work, so a log
shows the work went on without filling up.  Work done within ``after``
seconds draws nothing.
"""
import sys
import time
from typing import Optional, TextIO


class ProgressBar:
    """Call it with (done, total) as work finishes; ``close`` ends the line."""

    def __init__(self, label: str, stream: Optional[TextIO] = None, after: float = 1.0,
                 width: int = 30) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.after = after
        self.width = width
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.started = time.monotonic()
        self.drawn = False
        self._last_tenth = -1

    def __call__(self, done: int, total: int) -> None:
        """Show that ``done`` of ``total`` items are finished."""
        elapsed = time.monotonic() - self.started
        if elapsed < self.after and not self.drawn:
            return
        tenth = (10 * done) // max(total, 1)
        if not self.tty and tenth == self._last_tenth and done < total:
            return
        self._last_tenth = tenth
        filled = (self.width * done) // max(total, 1)
        bar = '#' * filled + '-' * (self.width - filled)
        left = elapsed / done * (total - done) if done else float('nan')
        text = (f'{self.label} [{bar}] {done}/{total} runs, {elapsed:.1f} s'
                + (f', ~{left:.0f} s left' if done < total and left == left else ''))
        self.stream.write(('\r' + text) if self.tty else text + '\n')
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """End the bar's line (terminals only)."""
        if self.drawn and self.tty:
            self.stream.write('\n')
            self.stream.flush()
