"""The live MAVLink link: sends packets, answers what ground stations ask for,
ignores everything else. Nothing that arrives changes the run, and a missing
or refusing peer never blocks or fails it: the first error is reported once,
then the link goes quiet."""

from __future__ import annotations

import contextlib
import socket
import sys

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

DEFAULT_URL = "udpout:127.0.0.1:14550"
_MAX_INBOUND_PER_TICK = 64
_NETWORK = ("tcp:", "tcpin:", "udpin:", "udpout:", "udpbcast:", "udp:")


class LinkError(ValueError):
    """A strict link (``harness replay``) that cannot open."""


def network_address(url: str) -> tuple[str, str, int] | None:
    """(prefix, host, port) of a network URL such as ``udpout:HOST:PORT``; None for a
    serial device. ValueError where the address is malformed."""
    prefix = next((p for p in _NETWORK if url.startswith(p)), None)
    if prefix is None:
        return None
    host, _, port = url[len(prefix) :].rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"expected {prefix}HOST:PORT with a port from 1 to 65535, got {url!r}")
    return prefix, host, int(port)


def _resolved(url: str) -> str:
    """The URL with its host looked up once (pymavlink's UDP link would look it up for
    every packet, which takes seconds each for a name that does not resolve)."""
    address = network_address(url)
    if address is None:
        return url
    prefix, host, port = address
    try:
        ip = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except OSError as exc:
        raise OSError(f"cannot resolve host {host!r}: {exc}") from None
    return f"{prefix}{ip}:{port}"


class LiveLink:
    """``strict``: a link that cannot open raises LinkError instead of warning (a
    replay has nothing to do without it; a run goes on and writes its tlog)."""

    def __init__(self, url: str, system_id: int, responder, warn=None, strict: bool = False):
        self.url, self.responder = url, responder
        self._warn = warn or (lambda text: print(f"warning: {text}", file=sys.stderr))
        self._warned = False
        self.conn = None
        try:  # one attempt: pymavlink's retries sleep a second each
            self.conn = mavutil.mavlink_connection(
                _resolved(url), source_system=system_id, source_component=1, retries=0, dialect="common"
            )
        except Exception as exc:
            if strict:
                raise LinkError(f"--mavlink {url}: link unavailable ({exc})") from None
            self._fail(f"MAVLink link {url} unavailable ({exc}); the run goes on, the tlog is still written")

    def _fail(self, text: str) -> None:
        if not self._warned:
            self._warn(text)
            self._warned = True

    def send(self, packet: bytes) -> None:
        if self.conn is None:
            return
        try:
            self.conn.write(packet)
        except OSError as exc:  # refused port, no route, peer gone: stay quiet from now on
            self._fail(f"MAVLink link {self.url}: {exc}; further errors are not reported")

    def poll(self) -> list:
        """Read what arrived; return the reply messages for the stream to send."""
        if self.conn is None:
            return []
        replies = []
        for _ in range(_MAX_INBOUND_PER_TICK):
            try:
                msg = self.conn.recv_match(blocking=False)
            except Exception:
                continue
            if msg is None:
                break
            if isinstance(msg, mavlink2.MAVLink_message):
                replies.extend(self.responder(msg))
        return replies

    def close(self) -> None:
        if self.conn is not None:
            with contextlib.suppress(OSError):
                self.conn.close()
            self.conn = None
