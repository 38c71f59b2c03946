"""Run directory: summary.json, trace.csv, scenario.json. Every file is written
to a temporary name and renamed, so a reader never sees half a file."""

from __future__ import annotations

import csv
import gzip
import io
import os
import re
import tempfile
from pathlib import Path

import numpy as np


def can_create_in(folder: Path) -> bool:
    """Whether files and folders can be made in the existing ``folder``: tried, with a folder made
    and removed at once (permission bits do not bind root, and /proc refuses what access() allows)."""
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".harness-probe-"))
    except OSError:
        return False
    return True


def write_atomic(path: Path, data: str | bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 is for the temporary name only
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


_NEEDS_QUOTES = re.compile(r'[,"\r\n]')


def trace_csv(trace: dict[str, np.ndarray], digits: int = 15) -> str:
    """The trace as CSV text, floats to ``digits`` significant digits. A row is one %-format of
    all its cells (a campaign writes one trace a run: value by value it cost twice as long);
    a table with a key or a text cell that CSV must quote goes through the csv module."""
    keys = list(trace)
    columns = [
        trace[k].tolist() if trace[k].dtype.kind == "f" else [str(v) for v in trace[k].tolist()] for k in keys
    ]
    texts = [c for k, c in zip(keys, columns) if trace[k].dtype.kind != "f"]
    if any(_NEEDS_QUOTES.search(t) for t in (*keys, *(v for c in texts for v in c))):
        return _quoted_csv(keys, columns, digits)
    row = ",".join(f"%.{digits}g" if trace[k].dtype.kind == "f" else "%s" for k in keys) + "\n"
    return ",".join(keys) + "\n" + "".join(row % cells for cells in zip(*columns))


def _quoted_csv(keys: list[str], columns: list[list], digits: int) -> str:
    fmt = f"{{:.{digits}g}}".format
    cells = [[fmt(v) if isinstance(v, float) else v for v in c] for c in columns]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(keys)
    writer.writerows(zip(*cells))
    return buf.getvalue()


RUN_FILES = ("summary.json", "trace.csv", "scenario.json")  # what write_run writes in a run folder
DETECTIONS_FILE = "detections.csv"  # ... and, from a camera that keeps them (the rendered one), this
DETECTION_DIGITS = 7  # a detections table's floats: 1e-7 of a pixel or a metre; half the bytes


def write_run(result, out_dir: Path) -> None:
    out_dir = Path(out_dir)
    write_atomic(out_dir / "scenario.json", result.scenario.model_dump_json(indent=2) + "\n")
    write_atomic(out_dir / "trace.csv", trace_csv(result.trace))
    if result.detections is not None:
        write_atomic(out_dir / DETECTIONS_FILE, trace_csv(result.detections, DETECTION_DIGITS))
    result.summary.write(out_dir / "summary.json")


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """A trace.csv (or trace.csv.gz, as campaigns keep them) as columns."""
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out = {}
    for j, key in enumerate(header):
        column = [r[j] for r in body]
        try:
            out[key] = np.array([float(c) for c in column])
        except ValueError:
            out[key] = np.array(column)
    return out
