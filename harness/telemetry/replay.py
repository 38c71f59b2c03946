"""``harness replay``: stream a recorded tlog again, as recorded."""

from __future__ import annotations

from pathlib import Path

from .link import LiveLink
from .pacing import Pacer
from .tlog import read_messages


def replay(tlog_path: Path, url: str, realtime: float | None = None, warn=None) -> int:
    """Send every packet of the tlog to ``url``; returns how many were sent."""
    messages = read_messages(tlog_path)
    if not messages:
        return 0
    link = LiveLink(url, messages[0][1].get_srcSystem(), lambda msg: [], warn)
    pacer = Pacer(realtime) if realtime else None
    t0 = messages[0][0]
    for stamp, msg in messages:
        if pacer is not None:
            pacer.wait_until(stamp - t0)
        link.send(msg.get_msgbuf())
        link.poll()  # drain what the peer sends; nothing is answered during a replay
    link.close()
    return len(messages)
