"""Progress of a long run: simulated time, wall time and ETA, on one self-updating line.

On a terminal the line is redrawn a few times a second; in a log (not a TTY) a line is printed
every ``log_every`` seconds of wall time so CI and tox logs stay short but alive.

Our own line, not rich's Progress (measured: 1.8 against 6.9 us an update, and 190 ms to import):
rich writes nothing to a non-terminal until the end (80 characters for a whole run, where a CI log
needs a line every 10 s), and its ETA is by task count, not by simulated time.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def format_seconds(s: float) -> str:
    if s != s or s == float("inf"):
        return "--:--"
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h:d}:{m:02d}:{sec:02d}" if h else f"{m:02d}:{sec:02d}"


class Progress:
    """Call :meth:`update` with the simulated time; :meth:`close` at the end."""

    def __init__(self, end_time: float, label: str = "", stream: TextIO | None = None,
                 enabled: bool = True, log_every: float = 10.0, width: int = 24):
        self.end_time = float(end_time)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.log_every = log_every
        self.width = width
        self.start = time.perf_counter()
        self._last_draw = -1e9
        self._t0_sim: float | None = None
        self._t0_wall: float | None = None
        self.sim_time = 0.0
        self.info = ""
        #: callables run at every update (the runner's thread governor), whether or not it draws
        self.hooks: list = []

    def _eta(self, t_sim: float, wall: float) -> float:
        # rate measured from the first update on, so start-up cost (JIT, meshing) is not extrapolated
        if self._t0_sim is None or t_sim <= self._t0_sim:
            return float("nan")
        rate = (t_sim - self._t0_sim) / max(wall - self._t0_wall, 1e-9)
        return max(self.end_time - t_sim, 0.0) / rate if rate > 0 else float("inf")

    def remaining_s(self) -> float | None:
        """The run's own estimate of the wall time it has left (None before it can tell)."""
        eta = self._eta(self.sim_time, time.perf_counter() - self.start)
        return eta if eta == eta and eta != float("inf") else None

    def line(self) -> str:
        wall = time.perf_counter() - self.start
        frac = min(max(self.sim_time / self.end_time, 0.0), 1.0) if self.end_time > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        eta = self._eta(self.sim_time, wall)
        text = (f"{self.label} [{bar}] t = {self.sim_time:.3f}/{self.end_time:g} s  "
                f"wall {format_seconds(wall)}  ETA {format_seconds(eta)}")
        return text + (f"  {self.info}" if self.info else "")

    def update(self, t_sim: float, info: str = "") -> None:
        now = time.perf_counter()
        if self._t0_sim is None:
            self._t0_sim, self._t0_wall = float(t_sim), now - self.start
        self.sim_time = float(t_sim)
        if info:
            self.info = info
        for hook in self.hooks:
            hook()
        if not self.enabled:
            return
        interval = 0.2 if self.tty else self.log_every
        if now - self._last_draw < interval:
            return
        self._last_draw = now
        self._draw()

    def message(self, text: str) -> None:
        """A one-off line (e.g. 'meshing...') that does not disturb the bar."""
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r\033[K")
        self.stream.write(f"{self.label} {text}\n")
        self.stream.flush()

    def _draw(self) -> None:
        if self.tty:
            self.stream.write("\r\033[K" + self.line())
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        self._draw()
        if self.tty:
            self.stream.write("\n")
        self.stream.flush()


class NullProgress(Progress):
    def __init__(self, end_time: float = 1.0, label: str = ""):
        super().__init__(end_time, label, enabled=False)
