"""Which folder ``harness report`` was given: each kind the harness writes is known by the file
that marks it; a folder of none of them is refused with the kinds it expected and the nearest
folders that are one (below it first, then above)."""

from __future__ import annotations

from pathlib import Path

# (kind, the file that marks it), in the order they are tried
MARKS = (
    ("validate", "verdict.json"),
    ("falsify", "falsify.json"),
    ("estimate", "estimate.json"),
    ("campaign", "campaign.json"),
    ("run", "summary.json"),
)
CANDIDATES_SHOWN = 3
SEARCH_DEPTH = 3


def kind_of(folder: Path) -> str | None:
    """The kind of report a folder gets, or None: a run folder, or a folder of runs (nmpc/, pid/)."""
    folder = Path(folder)
    for kind, mark in MARKS:
        if (folder / mark).is_file():
            return kind
    if folder.is_dir() and any((d / "summary.json").is_file() for d in folder.iterdir() if d.is_dir()):
        return "run"
    return None


def candidates(folder: Path) -> list[tuple[Path, str]]:
    """The nearest folders that are a kind: below ``folder`` breadth first (to SEARCH_DEPTH
    levels, a kind's own sub-folders not entered), then its parents."""
    folder = Path(folder)
    found, level = [], [folder]
    for _ in range(SEARCH_DEPTH):
        deeper = []
        for parent in level:
            try:
                children = sorted(d for d in parent.iterdir() if d.is_dir())
            except OSError:
                continue
            for d in children:
                kind = kind_of(d)
                if kind is not None:
                    found.append((d, kind))
                else:
                    deeper.append(d)
        if found:
            return found[:CANDIDATES_SHOWN]
        level = deeper
    for parent in folder.resolve().parents:
        if (kind := kind_of(parent)) is not None:
            return [(parent, kind)]
    return []


def not_a_report_folder(folder: Path) -> str:
    """The one line for a folder of no kind: what was expected and the nearest candidates."""
    expected = ", ".join(f"{mark} ({kind})" for kind, mark in MARKS)
    near = candidates(folder)
    hint = (
        "; nearest: " + ", ".join(f"{p} ({kind})" for p, kind in near)
        if near
        else "; no such folder below or above it"
    )
    return (
        f"{folder}: not a folder the harness writes: expected one holding {expected}, or run folders "
        f"(nmpc/, pid/) with summary.json{hint}"
    )
