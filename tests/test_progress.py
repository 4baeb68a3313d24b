"""Progress bars: redrawn on a terminal, one plain line per interval in a log file."""

from __future__ import annotations

import io

from spaformer.progress import LineStream, progress_bar


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_off_a_terminal_frames_become_rate_limited_lines():
    out, clock = io.StringIO(), Clock()
    stream = LineStream(out, interval_s=10.0, clock=clock)
    stream.write("\rframe 1")  # the first frame is always shown
    clock.t = 9.9
    stream.write("\rframe 2")  # too soon
    clock.t = 10.0
    stream.write("\rframe 3")
    stream.write("\r          \r")  # tqdm's erase at close: nothing to print
    assert out.getvalue() == "frame 1\nframe 3\n"


def test_a_bar_on_a_file_has_no_carriage_returns():
    out = io.StringIO()
    bar = progress_bar(range(3), desc="epoch 1/2", unit="batch", file=out, interval_s=0.0)
    for i in bar:
        bar.set_postfix(loss=i)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and len(lines) == 4  # the start, then one line per update
    assert lines[0].startswith("epoch 1/2: 0/3 batch") and lines[-1].endswith("loss=2]")


def test_a_disabled_bar_prints_nothing():
    out = io.StringIO()
    assert list(progress_bar(range(3), desc="x", file=out, disable=True)) == [0, 1, 2]
    assert out.getvalue() == ""
