"""The falsification methods compared on the simulator: every built-in spec and the rare-failure
specs of this folder, each searched ten times (seeds 0-9) by the portfolio (the default),
CMA-ES alone and uniform random search, at the spec's budget.

    python studies/falsify-methods/run.py [--out reports/studies/falsify-methods] [--workers N]
                                          [--searches 10] [SPEC ...]

Each spec's runs go to OUT/SPEC/runs (normal run folders, one per evaluation, named by method,
search and evaluation), its statistics to OUT/SPEC/falsify.json (``repeat``: per method, the
falsification rate and the runs to the first falsifying case). Finished runs are read back, not
flown again: an interrupted study goes on where it stopped when started again. At the end the
table over every spec flown so far (``results.md`` beside this file) is printed: per spec and method, how many of the searches falsified and the
median runs to the first falsifying case, and the share of random search's draws that failed
(an estimate of the failure set's share of the space: failures over draws, each search's draws
being uniform and independent up to its first failure).

The methods see the same run seeds at the same search and evaluation number (the seed is the
spec's seed, the search and the evaluation), so they differ only by where they look.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import hypergeom

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from provenance import publish

from harness.campaign.rundirs import clear_partial_runs, finished_runs
from harness.falsify.search import (
    builtin_specs,
    load_spec,
    open_search_executor,
    scored,
    search,
    write_outputs,
)

HERE = Path(__file__).parent
METHODS = ("portfolio", "cmaes", "random")


def study_specs() -> list[str]:
    """The built-in specs by name, then this study's own by file."""
    return [*builtin_specs(), *(str(p) for p in sorted((HERE / "specs").glob("*.toml")))]


def spec_source(name: str) -> str:
    """A built-in name, this study's spec by name, or a file."""
    own = HERE / "specs" / f"{name}.toml"
    return str(own) if own.is_file() else name


def run_spec(name: str, out_root: Path, workers: int, searches: int) -> dict:
    spec, _, scenario_spec = load_spec(spec_source(name), {"method": "portfolio"})
    spec = spec.model_copy(update={"traces": False})  # the table needs the summaries alone
    out = out_root / spec.name
    out.mkdir(parents=True, exist_ok=True)
    clear_partial_runs(out)
    done = finished_runs(out)
    started = time.perf_counter()
    results = []
    with open_search_executor(out, spec, workers, None) as executor:
        for method in METHODS:
            for k in range(searches):
                results.append(search(spec, scenario_spec, executor, method, k, done, False, workers))
                write_outputs(out, spec, scenario_spec, results, True, complete=False)
    record = write_outputs(out, spec, scenario_spec, results, True, complete=True)
    # random search's draws that flew (an errored run is no draw of the failure set)
    random_rows = [r for res in results if res.method == "random" for r in scored(res.rows)]
    failures = sum(r.falsifying for r in random_rows)
    return {
        "spec": spec.name,
        "plant": spec.plant,
        "budget": spec.budget,
        "dimensions": len(spec.searched),
        "stats": {m: s.model_dump() for m, s in (record.repeat or {}).items()},
        "firsts": {m: [r.first_falsified_at for r in results if r.method == m] for m in METHODS},
        "random_failure_share": failures / len(random_rows) if random_rows else None,
        "random_draws": len(random_rows),
        "wall_s": time.perf_counter() - started,
        "flown_before": len(done),
    }


def table(rows: list[dict]) -> str:
    def cell(row, method):
        s = row["stats"][method]
        median = s["median_runs_to_falsify"]
        return (
            f"{s['falsified']}/{s['searches']}, {median:g}" if median is not None else f"0/{s['searches']}, -"
        )

    lines = [
        "| spec | plant | dims | budget | random's failing draws | portfolio | CMA-ES alone | random "
        "| portfolio against random | chance a method equal to random meets the criterion |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        share = row["random_failure_share"]
        chance = equal_method_meets(share, row["budget"], row["stats"]["random"]["searches"])
        lines.append(
            f"| {row['spec']} | {row['plant']} | {row['dimensions']} | {row['budget']} "
            f"| {100 * share:.1f} % of {row['random_draws']} "
            f"| {cell(row, 'portfolio')} | {cell(row, 'cmaes')} | {cell(row, 'random')} "
            f"| {verdict(row)} | {chance:.2f} |"
        )
    return "\n".join(lines)


def meets(a: list, b: list) -> bool:
    """The criterion on one spec, from each method's runs to the first falsifying case (None:
    not falsified): a falsifies at least as often as b, with a median no larger where both
    falsify."""
    fa, fb = [k for k in a if k is not None], [k for k in b if k is not None]
    if len(fa) < len(fb):
        return False
    return not (fa and fb and np.median(fa) > np.median(fb))


def equal_method_meets(share: float, budget: int, searches: int, trials: int = 20000) -> float:
    """How often a method exactly as good as random search meets the criterion against it, where
    every draw fails with probability ``share``: the criterion's power, by simulation (a search's
    first failure is geometric, cut at the budget)."""
    if share <= 0.0:
        return 1.0  # neither ever falsifies: both 0 of N, and the criterion holds
    rng = np.random.default_rng(25)
    firsts = rng.geometric(share, size=(trials, 2, searches))
    cut = [[[int(k) if k <= budget else None for k in s] for s in pair] for pair in firsts]
    return sum(meets(a, b) for a, b in cut) / trials


RARE_SHARE = 0.05  # a spec whose failing draws are rarer than this is a rare-failure spec


def pooled_against_random(rows: list[dict], method: str) -> tuple[int, int, int, float]:
    """Over the rare-failure specs (some of random's draws fail, fewer than ``RARE_SHARE``): the
    searches ``method`` and random falsified, the searches each made, and the one-sided p-value
    of ``method`` falsifying that many or more were it no better than random on any spec.

    The exact stratified test: given a spec's falsified searches over both methods, under the
    null hypothesis (the same rate on that spec) the method's share of them is hypergeometric;
    the specs' distributions convolve into the pooled count's."""
    null, count, theirs, searches = np.array([1.0]), 0, 0, 0
    for row in rows:
        if not 0.0 < row["random_failure_share"] < RARE_SHARE:
            continue
        ours = sum(k is not None for k in row["firsts"][method])
        random = sum(k is not None for k in row["firsts"]["random"])
        n, m = len(row["firsts"][method]), len(row["firsts"]["random"])
        null = np.convolve(null, hypergeom.pmf(np.arange(n + 1), n + m, ours + random, n))
        count, theirs, searches = count + ours, theirs + random, searches + n
    return count, theirs, searches, float(null[count:].sum())


def pooled_lines(rows: list[dict]) -> str:
    lines = []
    for method, label in (("portfolio", "The portfolio"), ("cmaes", "CMA-ES alone")):
        ours, random, searches, p_value = pooled_against_random(rows, method)
        lines.append(
            f"{label} falsified {ours} of {searches} searches on the rare-failure specs "
            f"(random's failing draws above 0 and below {100 * RARE_SHARE:g} %), random {random} of "
            f"{searches}; were it no better than random on any of them, {ours} or more would come "
            f"with probability p = {p_value:.3f} (exact stratified test)."
        )
    return "\n\n".join(lines)


def verdict(row: dict) -> str:
    """The criterion on one spec (``meets``): 'worse' where the portfolio does not meet it,
    'better' where it does and random does not meet it against the portfolio, else 'even'."""
    p, r = row["firsts"]["portfolio"], row["firsts"]["random"]
    if not meets(p, r):
        return "worse"
    return "even" if meets(r, p) else "better"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("specs", nargs="*", help="spec names or files (default: all)")
    parser.add_argument("--out", type=Path, default=Path("reports/studies/falsify-methods"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--searches", type=int, default=10)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    for name in args.specs or study_specs():
        row = run_spec(name, args.out, args.workers, args.searches)
        row["verdict"] = verdict(row)
        print(f"{row['spec']}: {row['verdict']} ({row['wall_s']:.0f} s)", file=sys.stderr, flush=True)
        (args.out / row["spec"] / "study.json").write_text(json.dumps(row, indent=1))
    # the table over every spec flown so far, in the study's order
    rows, missing = [], []
    for name in study_specs():
        spec_name = Path(name).stem
        done = args.out / spec_name / "study.json"
        (rows.append(json.loads(done.read_text())) if done.is_file() else missing.append(spec_name))
    body = table(rows) + "\n\n" + pooled_lines(rows)
    if missing:
        body += "\n\nNot yet flown: " + ", ".join(f"`{m}`" for m in missing) + "."
    command = "python studies/falsify-methods/run.py" + "".join(f" {s}" for s in args.specs)
    return publish(HERE / "results.md", command, started, body)


if __name__ == "__main__":
    sys.exit(main())
