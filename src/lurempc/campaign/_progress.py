"""The campaign's progress bar: runs done, runs per second, time left (internal)."""

from __future__ import annotations

import time
from types import TracebackType
from typing import Any

__all__ = ["RunProgress"]


class RunProgress:
    """A rich progress bar on standard error (if enabled) that also knows the rate in runs per second."""

    def __init__(self, total: int, *, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, 0, enabled
        self._t0 = time.perf_counter()
        self._bar: Any = None
        self._task: Any = None

    @property
    def rate(self) -> float:
        """Runs per second since the bar started."""
        elapsed = time.perf_counter() - self._t0
        return self.done / elapsed if elapsed > 0 else 0.0

    def __enter__(self) -> RunProgress:
        self._t0 = time.perf_counter()
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("campaign"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[rate]} runs/s"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._bar.__enter__()
            self._task = self._bar.add_task("campaign", total=self.total, rate="-")
        return self

    def advance(self, runs: int) -> None:
        self.done += runs
        if self._bar is not None:
            self._bar.update(self._task, advance=runs, rate=f"{self.rate:.2f}")

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.__exit__(kind, exc, tb)
