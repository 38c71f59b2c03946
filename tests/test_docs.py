"""The documentation: the generated references cover every scenario key and command-line flag,
each with a description; the README stays short, its two commands are the ones CI runs, and
its links resolve; no file points outside the repository."""

import re
import subprocess
from pathlib import Path

import pytest

from harness.config.scenario import Scenario
from harness.tools import reference

# the CLI's parser is built (never run) by the tests of the command-line reference: those are
# marked cli, the rest unit

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


@pytest.mark.unit
def test_every_scenario_key_has_a_description():
    undocumented = [row.key for row in reference.key_rows(Scenario) if not row.description.strip()]
    assert not undocumented, f"scenario keys without a description: {undocumented}"


@pytest.mark.cli
def test_every_command_line_argument_has_help():
    missing = [
        f"{name} {action.option_strings or action.dest}"
        for name, _, parser in reference.commands()
        for action in reference.options(parser)
        if not (action.help or "").strip()
    ]
    assert not missing, f"arguments without help: {missing}"


@pytest.mark.cli
def test_every_command_has_help():
    assert all(help_text.strip() for _, help_text, _ in reference.commands())


@pytest.mark.unit
def test_the_key_reference_lists_every_key_with_its_default_and_bounds():
    page = reference.scenario_keys_page()
    for row in reference.key_rows(Scenario):
        assert (f"`[{row.key}]`" if row.section else f"`{row.key}`") in page, row.key
    # one row read back against the schema: its type, default and bounds
    (line,) = [x for x in page.splitlines() if x.startswith("| `duration_s` |")]
    assert line == "| `duration_s` | float | 200.0 | > 0, <= 36000 | at least one control step |  |"
    (line,) = [x for x in page.splitlines() if x.startswith("| `wind.turbulence` |")]
    assert line.endswith("| jsbsim only |")  # the point-mass flies the steady wind only


@pytest.mark.cli
def test_the_cli_reference_lists_every_flag_of_every_command():
    page = reference.cli_page()
    for name, _, parser in reference.commands():
        assert f"## `{name}`" in page
        for action in reference.options(parser):
            for flag in action.option_strings or [action.metavar or action.dest]:
                assert flag in page, (name, flag)


@pytest.mark.unit
def test_the_output_file_reference_has_every_field_of_each_model():
    page = reference.json_files_page()
    for file_name, model in reference.json_files():
        assert f"## `{file_name}`: {model.__name__} {{#{file_name.split('.')[0]}}}" in page
        for field in model.model_json_schema(mode="serialization")["properties"]:
            assert f"| `{field}` |" in page, (file_name, field)


@pytest.mark.unit
def test_the_input_file_reference_has_every_key_of_each_file():
    page = reference.input_files_page()
    for _, model in reference.input_files():
        for field in model.model_json_schema()["properties"]:
            assert f"| `{field}` |" in page, (model.__name__, field)


@pytest.mark.unit
def test_the_trace_reference_documents_the_trace_columns():
    from harness.sim.trace_schema import BASE_COLUMNS, JSBSIM_COLUMNS, NAV_COLUMNS

    page = reference.trace_columns_page()
    for name in (*BASE_COLUMNS, *JSBSIM_COLUMNS, *NAV_COLUMNS):
        assert f"| `{name}` |" in page


@pytest.mark.unit
def test_readme_is_short_and_starts_with_the_two_commands():
    assert len(README.splitlines()) <= 200
    commands = re.findall(r"^    (pip install .*)$", README, flags=re.M)
    assert commands[:2] == [
        "pip install -e . && harness validate",
        "pip install -e '.[test]' && pytest -q -n 2 --dist loadfile",
    ]


@pytest.mark.unit
def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pytest -q -n 2 --dist loadfile" in ci
    assert "mkdocs build --strict" in ci


@pytest.mark.unit
def test_readme_links_resolve():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README) + re.findall(r'src="([^"]+)"', README)
    local = [link for link in links if not re.match(r"[a-z]+://", link)]
    assert local, "the README links into the docs"
    missing = [link for link in local if not (ROOT / link).exists()]
    assert not missing, missing


def tracked_files() -> list[Path]:
    """The repository's files: git's list where there is one, else the tree without outputs."""
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
        return [ROOT / line for line in out.splitlines() if (ROOT / line).is_file()]
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", "reports", "site", "build", "__pycache__"}
        return [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]


@pytest.mark.unit
def test_no_file_refers_to_a_document_outside_the_repository():
    outside = re.compile(r"DESIGN\.md|CONTRACTS|\.\./shared|\bissues? \d+", re.IGNORECASE)
    offenders = []
    for path in tracked_files():
        if path.suffix in {".png", ".npz", ".gz", ".pdf", ".svg", ".mp4"} or path == Path(__file__):
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        offenders += [
            f"{path.relative_to(ROOT)}:{n}"
            for n, line in enumerate(text.splitlines(), 1)
            if outside.search(line)
        ]
    assert not offenders, offenders


@pytest.mark.unit
def test_the_version_is_pyprojects():
    import tomllib

    import harness

    assert harness.__version__ == tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
