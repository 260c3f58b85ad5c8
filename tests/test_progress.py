"""Progress off a terminal: plain lines, about one per interval, never carriage returns."""

from __future__ import annotations

import io

import pytest
from tqdm import tqdm

from tissuestress.util import progress


class FakeClock:
    """time.monotonic that advances by ``step`` seconds at every call."""

    def __init__(self, step):
        self.now = 1000.0
        self.step = step

    def monotonic(self):
        self.now += self.step
        return self.now


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_off_a_terminal_one_line_per_interval_and_a_last_one(monkeypatch):
    clock = FakeClock(1.5)
    monkeypatch.setattr(progress, "time", clock)
    out = io.StringIO()
    bar = progress.progress_bar(None, total=400, desc="shear", unit="step", file=out)
    assert isinstance(bar, progress.LineProgress)
    for i in range(400):
        bar.update(1)
        bar.set_postfix(gamma=0.01 * i, iters=10 + i)  # would refresh a tqdm bar every call
    bar.close()
    bar.close()  # closing twice writes nothing more
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    elapsed = clock.now - 1000.0
    assert elapsed > 500  # many would-be refreshes
    # one line per 10 s of the clock at most, plus the last one
    assert len(lines) <= elapsed / progress.LOG_INTERVAL + 1
    assert len(lines) >= elapsed / progress.LOG_INTERVAL / 2
    assert lines[-1].startswith("shear: 400/400 step (100%)") and lines[-1].endswith("done")
    assert "ETA" in lines[0] and "gamma=" in lines[0]


def test_iteration_counts_and_closes(monkeypatch):
    monkeypatch.setattr(progress, "time", FakeClock(4.0))
    out = io.StringIO()
    items = list(progress.progress_bar(range(7), desc="sweep", unit="run", initial=3, file=out))
    assert items == list(range(7))
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("sweep: 10/10 run (100%)")


def test_on_a_terminal_a_live_tqdm_bar():
    out = Tty()
    bar = progress.progress_bar(range(3), desc="x", file=out)
    assert isinstance(bar, tqdm)
    assert list(bar) == [0, 1, 2]
    assert "\r" in out.getvalue()


@pytest.mark.parametrize("stream", [io.StringIO(), None])
def test_is_terminal_of_plain_and_missing_streams(stream):
    assert not progress.is_terminal(stream)
