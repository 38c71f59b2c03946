"""validate's progress on stderr, from its first run: the tqdm bar of ``batch`` and ``falsify``
on a terminal (or with HARNESS_PROGRESS=1), else one line a run as it starts; and a line for
each report as it is built (a silent half-minute is a bug)."""

from __future__ import annotations

import os
import sys
import time


class Progress:
    def __init__(self, total: int, stream=None, bar: bool | None = None):
        self.total, self.done, self.begun = total, 0, 0
        self.stream = stream or sys.stderr
        if bar is None:
            bar = self.stream.isatty() or os.environ.get("HARNESS_PROGRESS") == "1"
        self.bar = None
        if bar:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", dynamic_ncols=True, file=self.stream, desc="validate")
        self.started = time.monotonic()

    def starting(self, what: str, runs: int = 1) -> None:
        """``runs`` runs are about to fly (validate flies a scenario's laws together, several
        scenarios at once): their line (no bar) or the bar's description."""
        first, self.begun = self.begun + 1, self.begun + runs
        if self.bar is not None:
            self.bar.set_description_str(what, refresh=True)
        else:
            elapsed = time.monotonic() - self.started
            which = f"run {first}" if runs == 1 else f"runs {first}-{self.begun}"
            print(
                f"validate: {which} of {self.total}: {what} ({elapsed:.0f} s so far)",
                file=self.stream,
                flush=True,
            )

    def finished(self, runs: int = 1) -> None:
        self.done += runs
        if self.bar is not None:
            self.bar.update(runs)

    def note(self, line: str) -> None:
        """A step that is not a scenario run (a report being built, the campaign starting)."""
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
