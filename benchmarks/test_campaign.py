"""Campaign throughput and memory, apart from the unit tests:

    pytest benchmarks/test_campaign.py -s

A 500-run point-mass campaign on two workers: peak memory of the whole process
tree below 1 GB; the throughput is printed (runs per minute). Expanding a
2-million-run sweep (lazily, one run spec at a time): peak memory of the
process below 200 MB.
"""

import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

SWEEP = """
name = "mem500"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
samples = 125
[grid]
"wind.speed_mps" = [0.0, 1.0]
[random]
"camera.pixel_noise_px" = {dist = "uniform", low = 0.0, high = 1.0}
"""


def tree_rss_mb(pid: int) -> float:
    """Resident memory of a process and all its descendants, from /proc."""
    out = subprocess.run(["ps", "-e", "-o", "pid=,ppid=,rss="], capture_output=True, text=True).stdout
    children, rss = {}, {}
    for line in out.split("\n"):
        if line.strip():
            p, pp, r = map(int, line.split())
            children.setdefault(pp, []).append(p)
            rss[p] = r
    total, stack = 0, [pid]
    while stack:
        p = stack.pop()
        total += rss.get(p, 0)
        stack += children.get(p, [])
    return total / 1024


def test_500_run_campaign_memory_and_throughput(tmp_path: Path):
    sweep = tmp_path / "mem500.toml"
    sweep.write_text(SWEEP)
    start = time.time()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "harness",
            "batch",
            str(sweep),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    peak = [0.0]

    def sample():
        while proc.poll() is None:
            peak[0] = max(peak[0], tree_rss_mb(proc.pid))
            time.sleep(0.5)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    out = proc.communicate()[0]
    sampler.join()
    minutes = (time.time() - start) / 60
    print(
        f"\n500 point-mass runs on 2 workers: {minutes * 60:.0f} s, {500 / minutes:.0f} runs/minute, "
        f"peak memory of the process tree {peak[0]:.0f} MB"
    )
    assert "500 runs" in out
    assert peak[0] < 1024
    # the report over it: HTML and the paginated PDF
    start = time.time()
    report = subprocess.run(
        [sys.executable, "-m", "harness", "report", str(tmp_path / "out"), "--out", str(tmp_path / "report")],
        capture_output=True,
        text=True,
    )
    pdf = tmp_path / "report" / "report.pdf"
    print(f"its report (HTML + PDF): {time.time() - start:.0f} s, {pdf.stat().st_size / 1e6:.1f} MB of PDF")
    assert report.returncode == 0 and pdf.is_file(), report.stderr


def test_2_million_run_sweep_expands_in_constant_memory(benchmark):
    from harness.campaign.sweep import Sweep, expand

    sweep = Sweep.model_validate(
        {
            "plants": ["pointmass", "jsbsim"],
            "controllers": ["nmpc", "pid"],
            "samples": 500,
            "grid": {"wind.speed_mps": [0.003 * i for i in range(1000)]},
            "random": {"camera.pixel_noise_px": {"dist": "uniform", "low": 0.0, "high": 1.0}},
        }
    )
    assert sweep.run_count == 2_000_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def expand_all():
        ids = set()  # a sample of the ids, to check they are distinct
        n = 0
        for spec in expand(sweep, "paper"):
            n += 1
            if n % 1000 == 0:
                ids.add(spec.run_id)
        return n, len(ids)

    count, distinct = benchmark.pedantic(expand_all, rounds=1, iterations=1)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"\nexpanded {count:,} run specs in {benchmark.stats.stats.max:.1f} s; peak memory of the process "
        f"{peak:.0f} MB ({before:.0f} MB before)"
    )
    assert count == 2_000_000 and distinct == 2000
    assert peak < 200
