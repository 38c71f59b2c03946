"""Writes one results page per study into the site at build time (mkdocs-gen-files), from the
study's own folder: what its script says it measures, its committed inputs and every results
file it wrote. A study added under studies/ gets its page with no edit here."""

import ast
from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"


def description(folder: Path) -> str:
    """The script's own account: run.py's docstring."""
    return ast.get_docstring(ast.parse((folder / "run.py").read_text())) or ""


def as_markdown(text: str) -> str:
    """Indented lines (the usage) as a fenced block, so that nothing is swallowed."""
    out, block = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("    ") and line.strip():
            block.append(line[4:])
            continue
        if block:
            out += ["```text", *block, "```"]
            block = []
        out.append(line)
    return "\n".join(out).strip()


def page(folder: Path) -> str:
    name = folder.name
    inputs = sorted(
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if p.is_file() and p.suffix in (".toml", ".csv", ".json") and "__pycache__" not in p.parts
    )
    results = sorted(folder.glob("results*.md"))
    lines = [f"# Study: {name}", "", as_markdown(description(folder)), ""]
    lines += [f"The script: `studies/{name}/run.py`."]
    if inputs:
        lines += ["Its committed inputs: " + ", ".join(f"`studies/{name}/{i}`" for i in inputs) + "."]
    lines.append("")
    if not results:
        lines += ["No results are committed yet: the study has not been flown in full."]
    for result in results:
        if len(results) > 1:
            lines += [f"## {result.stem.removeprefix('results-')}", ""]
        lines += [result.read_text().strip(), ""]
    return "\n".join(lines) + "\n"


def studies() -> list[Path]:
    return sorted(p for p in STUDIES.iterdir() if p.is_dir() and (p / "run.py").is_file())


index = [
    "# Every study",
    "",
    "One page per study, each made from the study's folder when the site is built: what it "
    "measures, its committed inputs and the results it last wrote, headed by the command, the "
    "commit, the machine and the time it took.",
    "",
]
for folder in studies():
    with mkdocs_gen_files.open(f"results/studies/{folder.name}.md", "w") as f:
        f.write(page(folder))
    first = description(folder).split("\n\n")[0].replace("\n", " ")
    index.append(f"- [{folder.name}](studies/{folder.name}.md): {first}")
with mkdocs_gen_files.open("results/every-study.md", "w") as f:
    f.write("\n".join(index) + "\n")
