"""The live status line of a matrix run, drawn by tqdm.

    [######..................] 6/10 cells, ok 3 failed 1 running 2 skipped 2 | 0.52cell/s | elapsed 00:07 ETA 00:07

On a terminal the line is redrawn in place (at most every 0.2 s); in a log (a stream that is not a
terminal) a new line is written at most every 10 s, so that logs stay readable.
"""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

BAR_FORMAT = "[{bar:24}] {n_fmt}/{total_fmt} cells{postfix} | {rate_fmt} | elapsed {elapsed} ETA {remaining}"
TTY_INTERVAL_S = 0.2  # s between redraws on a terminal
LOG_INTERVAL_S = 10.0  # s between lines in a log


class _Discard:
    """A stream that drops what is written (tqdm draws nothing itself in log mode)."""

    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass


class Progress:
    """Cells finished / total (skipped ones count as finished), ok, failed, running, rate, ETA."""

    def __init__(self, total: int, skipped: int = 0, stream=None, min_interval_s: float | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s if min_interval_s is not None else (
            TTY_INTERVAL_S if self.tty else LOG_INTERVAL_S)
        self.skipped = skipped
        self.ok = 0
        self.failed = 0
        self.running = 0
        self._bar = tqdm(total=total, initial=skipped, unit="cell", bar_format=BAR_FORMAT,
                         file=self.stream if self.tty else _Discard(), ascii=None if self.tty else ".#",
                         mininterval=self.min_interval_s, smoothing=0.0, leave=True)  # rate: the run's average
        self._shown = -float("inf")

    def set_running(self, n: int) -> None:
        """``n`` cells are running now."""
        self.running = n
        self._show()

    def cell_finished(self, ok: bool) -> None:
        """One more cell has its row (``ok``: status 'ok')."""
        if ok:
            self.ok += 1
        else:
            self.failed += 1
        self._bar.update(1)
        self._show()

    def line(self) -> str:
        """The status line as it is now."""
        self._bar.set_postfix_str(self._counts(), refresh=False)
        return str(self._bar)

    def close(self) -> None:
        """Draw the final line and end it."""
        self._show(force=True)
        self._bar.close()

    def _counts(self) -> str:
        skip = f" skipped {self.skipped}" if self.skipped else ""
        return f"ok {self.ok} failed {self.failed} running {self.running}{skip}"

    def _show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._shown < self.min_interval_s:
            return
        self._shown = now
        line = self.line()
        if self.tty:
            self._bar.refresh()
        else:
            self.stream.write(line + "\n")
            self.stream.flush()
