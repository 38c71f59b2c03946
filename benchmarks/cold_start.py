"""What the first run after an install costs: numba compiles every kernel the run touches the
first time and caches it (``cache=True``), so a first run pays for compilation, and later
processes load the cache.

    python benchmarks/cold_start.py [pointmass|jsbsim]

Three runs of ``harness run paper --no-figures``, each in a new process:
    cold:   an empty numba cache (NUMBA_CACHE_DIR set to a new folder): compiles everything
    cached: the same cache, now full: loads the compiled code
and the warm run's own wall time (``summary.json``: ``wall_time_s``, the loop alone, in the
cached process). Compile seconds = cold - cached. Prints one JSON line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed_run(plant: str, cache_dir: str, out: Path) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    command = [
        sys.executable,
        "-m",
        "harness",
        "run",
        "paper",
        "--plant",
        plant,
        "--no-figures",
        "--out",
        str(out),
    ]
    start = time.perf_counter()
    subprocess.run(command, env=env, check=False, capture_output=True)
    return time.perf_counter() - start


def cold_start(plant: str = "pointmass") -> dict:
    with tempfile.TemporaryDirectory() as folder:
        cache, out = str(Path(folder) / "numba-cache"), Path(folder) / "run"
        cold = timed_run(plant, cache, out)
        cached = timed_run(plant, cache, out)
        loop_s = json.loads((out / "summary.json").read_text())["wall_time_s"]
    return {
        "plant": plant,
        "first_run_s": round(cold, 2),
        "cached_run_s": round(cached, 2),
        "compile_s": round(cold - cached, 2),
        "loop_s": round(loop_s, 2),
    }


if __name__ == "__main__":
    print(json.dumps(cold_start(sys.argv[1] if len(sys.argv) > 1 else "pointmass")))
