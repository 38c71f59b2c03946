"""``harness replay``: stream a recorded tlog again, as recorded."""

from __future__ import annotations

from pathlib import Path

from harness.telemetry.link import LiveLink
from harness.telemetry.pacing import Pacer
from harness.telemetry.tlog import read_messages


class ReplayError(ValueError):
    """A file that is not a recording to replay."""


def _looks_like_tlog(path: Path) -> bool:
    """A tlog record starts with an 8-byte timestamp, then a MAVLink start byte (1.0 or 2.0)."""
    with open(path, "rb") as fh:
        head = fh.read(9)
    return len(head) == 9 and head[8] in (0xFE, 0xFD)


def replay(tlog_path: Path, url: str, realtime: float | None = None, warn=None) -> int:
    """Send every packet of the tlog to ``url``; returns how many were sent. ReplayError
    where the file holds no packet, LinkError where the link cannot open."""
    messages = read_messages(tlog_path) if _looks_like_tlog(tlog_path) else []
    if not messages:
        raise ReplayError(f"{tlog_path}: holds no MAVLink packets (expected a .tlog recording)")
    link = LiveLink(url, messages[0][1].get_srcSystem(), lambda msg: [], warn, strict=True)
    pacer = Pacer(realtime) if realtime else None
    t0 = messages[0][0]
    for stamp, msg in messages:
        if pacer is not None:
            pacer.wait_until(stamp - t0)
        link.send(msg.get_msgbuf())
        link.poll()  # drain what the peer sends; nothing is answered during a replay
    link.close()
    return len(messages)
