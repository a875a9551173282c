"""Progress of a study: a tqdm bar on a terminal, plain lines otherwise.

tqdm writes carriage-return updates even into a log file; without a TTY this prints one line
every few seconds (and at the end) with cases done, rate and ETA, which reads well in CI logs.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Cases done, rate and ETA.

    Parameters
    ----------
    total : int
        Number of cases of the study.
    done : int
        Cases already finished (skipped on resume); they do not count in the rate.
    desc : str
        Label.
    enabled : bool
        Show anything at all.
    stream : file, optional
        Output (default ``sys.stderr``).
    interval_s : float
        Minimum time between plain lines [s].
    """

    def __init__(
        self,
        total: int,
        done: int = 0,
        *,
        desc: str = "cases",
        enabled: bool = True,
        stream: TextIO | None = None,
        interval_s: float = 5.0,
    ) -> None:
        self.total, self.done, self.desc = int(total), int(done), desc
        self.start_done = self.done
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.interval_s = interval_s
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=self.done,
                desc=desc,
                unit="case",
                file=self.stream,
                smoothing=0.1,
                dynamic_ncols=True,
            )
        elif enabled and self.done:
            self._line(f"{self.done} of {self.total} already done, resuming")

    def _line(self, text: str) -> None:
        print(f"{self.desc}: {text}", file=self.stream, flush=True)

    @property
    def rate(self) -> float:
        el = time.perf_counter() - self.t0
        n = self.done - self.start_done
        return n / el if el > 0 and n > 0 else 0.0

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            return
        now = time.perf_counter()
        if now - self._last >= self.interval_s or self.done >= self.total:
            self._last = now
            rate = self.rate
            left = self.total - self.done
            eta = f"{left / rate:.0f} s" if rate > 0 else "?"
            pct = 100.0 * self.done / self.total if self.total else 100.0
            self._line(f"{self.done}/{self.total} ({pct:.0f} %)  {rate:.2f} cases/s  ETA {eta}")

    def set_total(self, total: int) -> None:
        """Adjust the total (the characteristic wind curves learn theirs while they run)."""
        self.total = int(total)
        if self._bar is not None:
            self._bar.total = self.total
            self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
