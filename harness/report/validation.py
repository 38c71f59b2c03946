"""The validation report (DIR/report/validation.html and .pdf): validate's verdict.json as a
dossier. Page 1: the verdict line as printed, the law and its variant settings, the counts it
rests on (each named by its law), every check, and what the verdict does not cover; then the
failures with their repeat commands, the scenario table, JSBSim against the point-mass, and
links to the campaign's and the runs' reports."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from harness.report.document import Bullets, Code, Document, Figure, Links, Section, Table, setting
from harness.report.run import read_json

VERDICT_FILE = "verdict.json"  # harness.validation.dossier.VERDICT_FILE, without its imports
STEM = "validation"
FAILURES_SHOWN = 20


def _n(x, digits: str = ".1f") -> str:
    return "-" if x is None else format(x, digits)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _who(record: dict) -> str:
    settings = record.get("settings") or []
    law = record["law"].upper()
    return f"{law} with {', '.join(settings)}" if settings else f"{law} (the paper's law, no variant setting)"


def counts_table(record: dict) -> Table:
    """One row a law: the verdict's counts are the law under validation's (its row first)."""
    rows = []
    for law, c in record["counts"].items():
        envelope = (
            f"{c['envelope_failed']} of {c['envelope_runs']}" if c.get("envelope_runs") is not None else "-"
        )
        rows.append(
            [
                law.upper(),
                c["role"],
                f"{c['scenario_failed']} of {c['scenario_runs']}",
                f"{c['campaign_failed']} of {c['campaign_runs']}",
                c["errored"],
                f"{c['failed']} of {c['judged']}",
                envelope,
            ]
        )
    law = record["law"].upper()
    mine = record["counts"][record["law"]]
    return Table(
        [
            "law",
            "role",
            "scenario runs failing",
            "campaign runs failing",
            "errored",
            "runs failing (verdict)",
            "envelope runs failing",
        ],
        rows,
        f"The verdict's counts are {law}'s: {mine['failed']} of {mine['judged']} runs (scenario and campaign "
        f"runs that flew) fail a requirement."
        + (
            " The campaign report counts both laws together: its runs are the sum of the two rows' campaign runs."
            if record.get("campaign")
            else ""
        ),
    )


def checks_table(record: dict) -> Table:
    rows = []
    for c in record["checks"]:
        result = c["passed"] if c["status"] in ("passed", "failed") else "error (not judged)"
        rows.append([c["name"], result, c.get("detail", "")])
    return Table(["check", "result", "detail"], rows, "Every check the verdict rests on")


def failures_section(record: dict) -> Section:
    """Each failed check's explanation and the command that repeats it; the campaign's failures
    of the law; the envelope's most likely failure."""
    blocks: list = []
    failed = [c for c in record["checks"] if c["status"] == "failed"]
    for c in failed:
        if c.get("explanation"):
            blocks.append(f"{c['name']}: {c['explanation']}")
            blocks.append(Code([c["repeat"]]))
    campaign = record.get("campaign")
    if campaign:
        mine = [f for f in campaign["failures"] if f["law"] == record["law"]]
        if mine:
            blocks.append(
                f"{len(mine)} runs of {record['law'].upper()} in campaign '{campaign['name']}' fail a "
                f"requirement{f' (the first {FAILURES_SHOWN} shown)' if len(mine) > FAILURES_SHOWN else ''}; "
                "each repeats alone with its command:"
            )
            blocks.append(
                Table(
                    ["run", "values", "fails", "outcome", "explanation"],
                    [
                        [
                            f["run_id"],
                            ", ".join(f"{k} = {setting(v)}" for k, v in f["values"].items()),
                            ", ".join(f["failed"]),
                            f["outcome"],
                            f["explanation"],
                        ]
                        for f in mine[:FAILURES_SHOWN]
                    ],
                )
            )
            blocks.append(Code([f["repeat"] for f in mine[:FAILURES_SHOWN] if f.get("repeat")]))
    e = record.get("envelope")
    if e and e.get("most_likely"):
        best = e["most_likely"]
        blocks.append(
            f"Envelope '{e['name']}': its most likely failure, {best['run_id']}: {best['explanation']}"
        )
        if e.get("repeat"):
            blocks.append(Code([e["repeat"]]))
    if not blocks:
        blocks.append(f"No run of {record['law'].upper()} failed a requirement.")
    return Section("Failures and how to repeat them", blocks)


def scenario_table(record: dict) -> Table:
    rows = [
        [
            r["scenario"],
            r["plant"],
            r["law"].upper(),
            r["role"],
            r["outcome"],
            "error" if r["errored"] else r["passed"],
            _n(r["closest_approach_centre_m"]),
            _n(r["no_collision_surface_margin_m"]),
            _n(r["max_los_deg"]),
            _n(r["control_effort"], ".2f"),
            _n(None if r["saturated_fraction"] is None else 100 * r["saturated_fraction"]),
            _n(r["solve_p99_ms"], ".2f"),
            _n(r["overall"], ".2f"),
        ]
        for r in record["scenarios"]
    ]
    return Table(
        [
            "scenario",
            "plant",
            "law",
            "role",
            "outcome",
            "requirements",
            "closest approach, centre to centre [m]",
            "no-collision margin, surface [m]",
            "max LOS [deg]",
            "effort",
            "at a limit [%]",
            "solve p99 [ms]",
            "overall margin",
        ],
        rows,
        "Each scenario on each plant, both laws. Closest approach: the least distance between the UAV's and "
        "an obstacle's centres; no-collision margin: the least distance to an obstacle's surface (the "
        "centre distance less its radius; >= 0 where the requirement holds). 'paper-rendered' is the paper "
        "scenario on JSBSim with the rendered camera in the loop.",
    )


def deviation_section(record: dict) -> Section:
    dev = record.get("deviations_m") or {}
    law = record["law"].upper()
    if not dev:
        return Section("JSBSim against the point-mass", ["No scenario flew on both plants."])
    fig, ax = plt.subplots(figsize=(6.5, 2.4))
    ax.barh(list(dev), list(dev.values()), color="#1f77b4")
    ax.set_xlabel(f"largest distance between {law}'s JSBSim and point-mass paths [m]")
    ax.invert_yaxis()
    fig.tight_layout()
    return Section(
        "JSBSim against the point-mass",
        [
            Table(
                ["scenario", f"{law}: largest JSBSim vs point-mass deviation [m]"],
                [[k, _n(v)] for k, v in dev.items()],
                "The same scenario and law on the six-degree-of-freedom airframe and on the point-mass model, "
                "compared at the same times",
            ),
            Figure(f"{law} on JSBSim against its point-mass trajectory, per scenario", fig),
        ],
    )


def links_section(record: dict, folder: Path, out_dir: Path) -> Section:
    """Links relative to the report's folder to every other report and output of validate."""
    items = []
    for r in record.get("reports", []):
        target = folder / r["html"]
        items.append((f"report: {r['html']}", _relative(target, out_dir)))
        if r.get("pdf"):
            items.append((f"report (PDF): {r['pdf']}", _relative(folder / r["pdf"], out_dir)))
    if record.get("campaign"):
        items.append(
            (
                f"campaign '{record['campaign']['name']}' runs and summary.csv",
                _relative(folder / "campaign", out_dir),
            )
        )
    if record.get("envelope") and record["envelope"].get("folder"):
        items.append(
            (
                f"envelope '{record['envelope']['name']}' estimate",
                _relative(folder / record["envelope"]["folder"], out_dir),
            )
        )
    items.append(("verdict.json", _relative(folder / VERDICT_FILE, out_dir)))
    return Section("Reports and outputs", [Links(items)])


def _relative(target: Path, base: Path) -> str:
    import os

    return os.path.relpath(Path(target).resolve(), Path(base).resolve())


def validation_document(folder: Path, out_dir: Path | None = None) -> Document:
    folder = Path(folder)
    out_dir = Path(out_dir) if out_dir is not None else folder / "report"
    record = read_json(folder / VERDICT_FILE, ("law", "verdict", "ready", "checks", "not_covered", "counts"))
    law = record["law"].upper()
    verdict_lines = record.get("verdict_lines") or [record["verdict"]]
    front = [
        f"The law under validation: {_who(record)}. The reference law, {record.get('baseline', 'pid').upper()}, "
        "is flown beside it and reported, not judged.",
        counts_table(record),
        checks_table(record),
    ]
    if len(verdict_lines) > 1:  # the verdict's own words after the numbers it rests on
        front += [
            "The verdict, as printed after its first line:",
            Bullets([line.strip() for line in verdict_lines[1:]]),
        ]
    sections = [
        Section("Verdict", front),
        Section("What this verdict does not cover", [Bullets(record["not_covered"])]),
        failures_section(record),
        Section("Scenario runs", [scenario_table(record)]),
        deviation_section(record),
        links_section(record, folder, out_dir),
    ]
    passed = None if record.get("inconclusive") else bool(record["ready"])
    plan = record.get("plan", {})
    subtitle = (
        f"harness validate: {_count(len(plan.get('scenarios', [])), 'scenario')} on {', '.join(plan.get('plants', []))}"
        + (f", campaign '{record['campaign']['name']}'" if record.get("campaign") else "")
        + (f", envelope '{record['envelope']['name']}'" if record.get("envelope") else "")
        + f"; from {folder}"
    )
    return Document(f"Validation dossier: {law}", subtitle, sections, record["verdict"], passed, front=2)
