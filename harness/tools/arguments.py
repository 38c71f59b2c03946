"""The value types of the command line's flags: each turns the text of one flag into its
value or refuses it with one line (argparse.ArgumentTypeError), before anything runs."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path


def controllers(text: str) -> list[str]:
    from harness.sim.closed_loop import CONTROLLERS

    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONTROLLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"expected one or more of {', '.join(CONTROLLERS)} separated by commas, got {text!r}"
        )
    return names


def first_existing(path: Path) -> Path | None:
    return next((p for p in (path, *path.parents) if p.exists()), None)


def check_creatable(found: Path | None) -> None:
    """Refuse an output whose nearest existing folder takes nothing new (read-only, /proc)."""
    from harness.sim.outputs import can_create_in

    if found is not None and not can_create_in(found):
        raise argparse.ArgumentTypeError(f"expected a place to write, but nothing can be created in {found}")


def out_folder(text: str) -> Path:
    """An output folder: an existing folder, or one that can be made (no file in the way)."""
    path = Path(text)
    found = first_existing(path)
    if found is not None and not found.is_dir():
        raise argparse.ArgumentTypeError(f"expected a folder, but {found} is a file")
    check_creatable(found)
    return path


def tlog_file(text: str) -> Path:
    """A telemetry file name: not a folder, and no file in the way of its folder."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file name, but {path} is a folder")
    found = first_existing(path.parent)
    if found is not None and not found.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file in a folder, but {found} is a file")
    check_creatable(found)
    return path


def factor(text: str) -> float:
    from harness.telemetry.pacing import REALTIME_RANGE

    try:
        value = float(text)
    except ValueError:
        value = math.nan
    low, high = REALTIME_RANGE
    if not low <= value <= high:  # nan fails too
        raise argparse.ArgumentTypeError(
            f"expected a factor of real time from {low:g} to {high:g}, got {text!r}"
        )
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return value


WORKERS_PER_CORE = 4  # more local workers than this per core only thrash


def workers(text: str) -> int:
    """--workers: a positive whole number, at most WORKERS_PER_CORE x the cores of this machine."""
    cores = os.cpu_count() or 1
    limit = WORKERS_PER_CORE * cores
    value = positive_int(text)
    if value > limit:
        raise argparse.ArgumentTypeError(
            f"expected at most {limit} local worker processes ({WORKERS_PER_CORE} x the {cores} cores here), "
            f"got {value}; use --scheduler for more"
        )
    return value


def video_file(text: str) -> str:
    if text:
        from harness.sim.video import VideoError, check_video_path

        try:
            check_video_path(Path(text))
        except VideoError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("--video: ")) from None
    return text


def mavlink_url(text: str) -> str:
    from harness.telemetry.link import network_address

    try:
        address = network_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    # pymavlink would start a program given as a path ("--mavlink /bin/ls"): only devices pass
    if address is None and not text.startswith("/dev/") and not text.upper().startswith("COM"):
        raise argparse.ArgumentTypeError(
            f"expected udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or a serial device /dev/..., got {text!r}"
        )
    return text


def scheduler_address(text: str) -> str:
    """A Dask scheduler address: tcp://HOST:PORT, tls://HOST:PORT (its certificates from the Dask
    configuration), or HOST:PORT (tcp). Whether one answers is checked before a campaign starts."""
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    host, _, port = rest.rpartition(":")
    if not (scheme in ("tcp", "tls") and host and port.isdigit() and 1 <= int(port) <= 65535):
        raise argparse.ArgumentTypeError(
            f"expected tcp://HOST:PORT (or tls://HOST:PORT) or HOST:PORT, got {text!r}"
        )
    return text
