"""The .tlog format: each record an 8-byte big-endian microsecond timestamp, then
the packet's bytes (what mavutil and mavlogdump.py read)."""

from __future__ import annotations

import os
import struct
import tempfile
from pathlib import Path

# 2026-01-01T00:00:00Z: a fixed epoch so the same run gives the same file
EPOCH_US = 1_767_225_600 * 1_000_000


def timestamp_us(sim_time_s: float) -> int:
    return EPOCH_US + round(sim_time_s * 1e6)


class TlogWriter:
    """Writes to a temporary file beside the target and renames it on close,
    so an interrupted run leaves no half-written tlog under the final name."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp")
        self._fh = os.fdopen(fd, "wb")

    def write(self, sim_time_s: float, packet: bytes) -> None:
        self._fh.write(struct.pack(">Q", timestamp_us(sim_time_s)) + packet)

    def close(self) -> None:
        if self._fh.closed:
            return
        self._fh.close()
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)

    def discard(self) -> None:
        if not self._fh.closed:
            self._fh.close()
        Path(self._tmp).unlink(missing_ok=True)


def read_messages(path: Path):
    """(timestamp_s, message) for every packet in a tlog, via pymavlink."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA":
            out.append((msg._timestamp, msg))
    conn.close()
    return out
