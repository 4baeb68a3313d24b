"""Progress bars that behave on a terminal and in a log file alike (one home for every command's bar).

On a terminal :func:`progress_bar` is an ordinary tqdm bar redrawn in place. When its stream is
not a terminal (output redirected to a file, a CI log, ``nohup``), carriage-return frames would
pile up into one unreadable line, so it prints one plain line at most every ``LOG_INTERVAL_S``
seconds instead (plus one at the start), and nothing to erase at the end.
"""

from __future__ import annotations

import io
import sys
import time
from collections.abc import Iterable
from typing import Any, TextIO

from tqdm import tqdm

LOG_INTERVAL_S = 30.0  # seconds between progress lines when the stream is not a terminal
LINE_FORMAT = "{desc}: {n_fmt}/{total_fmt} {unit} [{elapsed} elapsed, {remaining} left, {rate_fmt}{postfix}]"


class LineStream(io.TextIOBase):
    """A text stream for tqdm off a terminal: a frame becomes one line when ``interval_s`` seconds have
    passed since the last line (the first frame always); other frames and erase frames are dropped.

    The rate limit lives here, not in tqdm's ``mininterval``, because ``set_postfix`` redraws at once.
    """

    def __init__(self, stream: TextIO, interval_s: float = LOG_INTERVAL_S, clock=time.monotonic):
        self.stream, self.interval_s, self.clock = stream, interval_s, clock
        self.last: float | None = None

    def write(self, s: str) -> int:
        text = s.replace("\r", "").strip()
        now = self.clock()
        if text and (self.last is None or now - self.last >= self.interval_s):
            self.stream.write(text + "\n")
            self.last = now
        return len(s)

    def flush(self) -> None:
        self.stream.flush()


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def progress_bar(iterable: Iterable | None = None, *, desc: str, total: int | None = None, unit: str = "it",
                 disable: bool = False, leave: bool = False, initial: int = 0, file: TextIO | None = None,
                 interval_s: float = LOG_INTERVAL_S) -> tqdm:
    """A tqdm bar over ``iterable`` (or updated by hand) on ``file`` (default: stderr).

    A terminal gets the redrawn bar; any other stream gets one line per ``interval_s`` seconds
    (at most; a line is printed when an update arrives after that time). ``disable``: no output.
    """
    stream = sys.stderr if file is None else file
    if disable:
        return tqdm(iterable, total=total, disable=True)
    if _is_terminal(stream):
        return tqdm(iterable, desc=desc, total=total, unit=unit, leave=leave, initial=initial, file=stream,
                    dynamic_ncols=True)
    return tqdm(iterable, desc=desc, total=total, unit=unit, leave=False, initial=initial,
                file=LineStream(stream, interval_s), bar_format=LINE_FORMAT)
