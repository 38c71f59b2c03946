"""What a command leaves for the CLI to print: its lines and its exit status; and an interrupt
with the message that says how to go on."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Finished:
    lines: tuple[str, ...]
    status: int

    def __post_init__(self):
        object.__setattr__(self, "lines", tuple(self.lines))


class Interrupted(Exception):
    """Ctrl-C in a long command: its finished work is kept; the message says how to resume."""
