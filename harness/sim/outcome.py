"""How a run ended, defined once: the closed loop decides it and the summary records it
(closed_loop.py and verdict/summary.py both import it from here, neither from the other)."""

from __future__ import annotations

from enum import StrEnum


class Outcome(StrEnum):
    """The JSON holds the value ("reached", ...)."""

    REACHED = "reached"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    DIVERGED = "diverged"
    ERROR = "error"
