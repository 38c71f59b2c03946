"""The reference pages of the documentation, generated from the code that defines what they
describe, so that they cannot drift from it:

- the scenario keys, from the pydantic schema (name, type, default, bounds, description);
- the command line, from the argparse parser;
- ``summary.json``, ``campaign.json``, ``falsify.json`` and ``estimate.json``, and the sweep,
  spec and envelope files, from their models' JSON schemas;
- the trace columns, from ``harness.sim.trace_schema``.

``docs/gen_reference.py`` writes ``PAGES`` into the site at build time (mkdocs-gen-files);
``tests/test_docs.py`` fails where a key or a flag has no description."""

from __future__ import annotations

import argparse
import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import annotated_types
from pydantic import BaseModel
from pydantic_core import PydanticUndefined

# -- scenario keys ---------------------------------------------------------------------------


@dataclass(frozen=True)
class KeyRow:
    key: str  # dotted, as --set and sweeps address it; a list's items as N
    type: str
    default: str
    bounds: str
    description: str
    section: bool  # a table of keys, not a value


def _models_in(annotation) -> list[type[BaseModel]]:
    """The pydantic models an annotation holds (a section, a list of them, an optional one)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _is_list(annotation) -> bool:
    return typing.get_origin(annotation) is tuple and Ellipsis in typing.get_args(annotation)


def type_text(annotation) -> str:
    """A key's type in words: ``float``, ``one of "a", "b"``, ``3 numbers``, ``list of T``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Literal:
        return "one of " + ", ".join(f'"{a}"' if isinstance(a, str) else str(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        kinds = [type_text(a) for a in args if a is not type(None)]
        return " or ".join(kinds) + (" or none" if type(None) in args else "")
    if origin is typing.Annotated:
        return type_text(args[0])
    if origin is tuple:
        if Ellipsis in args:
            return f"list of {type_text(args[0])}"
        if len(set(args)) == 1:
            return f"{len(args)} {'numbers' if args[0] in (float, int) else type_text(args[0]) + 's'}"
        return "(" + ", ".join(type_text(a) for a in args) + ")"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "table"
    return getattr(annotation, "__name__", str(annotation))


_BOUNDS = ((annotated_types.Gt, ">", "gt"), (annotated_types.Ge, ">=", "ge"))
_UPPER = ((annotated_types.Lt, "<", "lt"), (annotated_types.Le, "<=", "le"))


def bounds_text(metadata) -> str:
    """``> 0, <= 90`` from a field's annotated-types constraints."""
    parts = []
    for kinds in (_BOUNDS, _UPPER):
        for item in metadata:
            for cls, sign, attr in kinds:
                if isinstance(item, cls):
                    parts.append(f"{sign} {getattr(item, attr):g}")
    return ", ".join(parts)


def _default_text(field) -> str:
    if field.default is PydanticUndefined:
        return "required" if field.default_factory is None else ""
    value = field.default
    if isinstance(value, BaseModel):
        return ""
    if isinstance(value, tuple) and value and isinstance(value[0], BaseModel):
        return f"{len(value)} items (the paper's)"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return str(value).lower()
    return "none" if value is None else str(value).replace("(", "[").replace(")", "]")


def _own_doc(model: type[BaseModel]) -> str:
    """A model's own docstring's first paragraph (not one inherited from BaseModel)."""
    doc = vars(model).get("__doc__") or ""
    return " ".join(doc.strip().split("\n\n")[0].split())


def key_rows(model: type[BaseModel], prefix: str = "") -> Iterator[KeyRow]:
    """Every key of a model, depth first, sections before their keys."""
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        sections = _models_in(field.annotation)
        if sections:
            inner = sections[0]
            listed = _is_list(field.annotation)
            yield KeyRow(
                key,
                "list of tables" if listed else "table" + (" or none" if field.default is None else ""),
                _default_text(field),
                "",
                field.description or _own_doc(inner),
                True,
            )
            yield from key_rows(inner, f"{key}.N." if listed else f"{key}.")
            continue
        yield KeyRow(
            key,
            type_text(field.annotation),
            _default_text(field),
            bounds_text(field.metadata),
            field.description or "",
            False,
        )


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def scenario_keys_page() -> str:
    from harness.config.scenario import Scenario
    from harness.plants.sections import PLANTS, plants_reading

    def read_by(key: str) -> str:
        plants = plants_reading(key.replace(".N.", ".0."))
        return "" if set(plants) == set(PLANTS) else f"{', '.join(plants)} only"

    lines = [
        "# Scenario keys",
        "",
        "Generated from the scenario schema (`harness/config/scenario.py` and the controllers' and",
        "autopilot's own configs): every key a scenario file, `--set KEY=VALUE`, a sweep, a",
        "falsification spec or an envelope can address. A file gives only what it changes; every",
        "other key keeps the default below, which is the paper's scenario. A list's items are",
        "addressed by index (`obstacles.0.radius_m`, shown here as `N`), a vector's components too",
        "(`uav.position_m.2`). Units are in the names (`_m`, `_mps`, `_deg`, `_s`, `_hz`, `_px`).",
        "A key that only one plant reads says so; setting it for runs of the other plant is refused",
        "(it would change nothing, yet be listed as a condition tested).",
        "",
        "| key | type | default | bounds | description | plant |",
        "|---|---|---|---|---|---|",
    ]
    for row in key_rows(Scenario):
        key = f"**`[{row.key}]`**" if row.section else f"`{row.key}`"
        lines.append(
            f"| {key} | {_cell(row.type)} | {_cell(row.default)} | {row.bounds} | {_cell(row.description)} "
            f"| {read_by(row.key)} |"
        )
    return "\n".join(lines) + "\n"


# -- the command line ------------------------------------------------------------------------


def _subcommands(
    parser: argparse.ArgumentParser, prefix: str
) -> Iterator[tuple[str, str, argparse.ArgumentParser]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield f"{prefix} {name}", helps.get(name) or "", sub
                yield from _subcommands(sub, f"{prefix} {name}")


def options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """A parser's own arguments and options (not --help, not its subcommands)."""
    return [
        a
        for a in parser._actions
        if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
        and a.help != argparse.SUPPRESS
    ]


def commands() -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(command, its help, its parser) for every command and subcommand of ``harness``."""
    from harness.cli import build_parser

    return list(_subcommands(build_parser(), "harness"))


def _argument_text(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`"
    names = ", ".join(action.option_strings)
    if action.nargs == 0:
        return f"`{names}`"
    metavar = action.metavar or (
        "{" + ",".join(map(str, action.choices)) + "}" if action.choices else action.dest.upper()
    )
    return f"`{names} {metavar}`"


def _argument_default(action: argparse.Action) -> str:
    default = action.default
    if action.nargs == 0 or default in (None, [], argparse.SUPPRESS):
        return ""
    return f"`{default}`"


def cli_page() -> str:
    lines = [
        "# Command line",
        "",
        "Generated from the argparse parser (`harness/cli.py`). Every command exits 0 on a pass,",
        "1 when the law failed a requirement (a finding), 2 on bad input (one line naming the file,",
        "the key and what was expected), 3 on a harness error and 130 when interrupted.",
        "",
    ]
    for name, help_text, parser in commands():
        if any(isinstance(a, argparse._SubParsersAction) for a in parser._actions):
            lines += [f"## `{name}`", "", help_text, ""]
            continue
        lines += [f"## `{name}`", "", help_text, "", "```", parser.format_usage().strip(), "```", ""]
        rows = options(parser)
        if rows:
            lines += ["| argument | default | description |", "|---|---|---|"]
            for action in rows:
                lines.append(
                    f"| {_argument_text(action)} | {_argument_default(action)} | {_cell(action.help or '')} |"
                )
            lines.append("")
    return "\n".join(lines)


# -- the JSON files --------------------------------------------------------------------------


def _anchor(prefix: str, name: str) -> str:
    """A definition's id on the page: the file's name first, as two files share definitions."""
    return f"{prefix}-{name.lower()}"


def _schema_type(prop: dict, prefix: str) -> str:
    if "$ref" in prop:
        name = prop["$ref"].rsplit("/", 1)[1]
        return f"[{name}](#{_anchor(prefix, name)})"
    if "anyOf" in prop:
        return " or ".join(_schema_type(p, prefix) for p in prop["anyOf"])
    if "enum" in prop:
        return "one of " + ", ".join(f"`{v}`" for v in prop["enum"])
    if "const" in prop:
        return f"`{prop['const']}`"
    kind = prop.get("type", "any")
    if kind == "array":
        items = prop.get("items") or prop.get("prefixItems")
        if isinstance(items, list):
            return f"array of {len(items)}"
        return f"array of {_schema_type(items, prefix)}" if items else "array"
    if kind == "object" and "additionalProperties" in prop and isinstance(prop["additionalProperties"], dict):
        return f"object of {_schema_type(prop['additionalProperties'], prefix)}"
    return kind


def _schema_table(title: str, schema: dict, level: str, prefix: str, anchor: str) -> list[str]:
    lines = [f"{level} {title} {{#{anchor}}}", ""]
    if schema.get("description"):
        lines += [" ".join(schema["description"].split()), ""]
    props = schema.get("properties", {})
    if not props:
        return [*lines, f"Type: {_schema_type(schema, prefix)}.", ""]
    required = set(schema.get("required", []))
    lines += ["| field | type | required | description |", "|---|---|---|---|"]
    for field, prop in props.items():
        lines.append(
            f"| `{field}` | {_cell(_schema_type(prop, prefix))} | {'yes' if field in required else ''} "
            f"| {_cell(prop.get('description', ''))} |"
        )
    return [*lines, ""]


def json_file_section(file_name: str, model: type[BaseModel]) -> str:
    schema = model.model_json_schema(mode="serialization")
    prefix = file_name.split(".")[0].replace(" ", "-")
    lines = _schema_table(f"`{file_name}`: {model.__name__}", schema, "##", prefix, prefix)
    for name, definition in schema.get("$defs", {}).items():
        lines += _schema_table(name, definition, "###", prefix, _anchor(prefix, name))
    return "\n".join(lines)


def json_files() -> list[tuple[str, type[BaseModel]]]:
    from harness.campaign.records import CampaignRecord
    from harness.estimation.records import EstimateJson
    from harness.falsify.records import FalsifyJson
    from harness.verdict.summary import RunSummary

    return [
        ("summary.json", RunSummary),
        ("campaign.json", CampaignRecord),
        ("falsify.json", FalsifyJson),
        ("estimate.json", EstimateJson),
    ]


def json_files_page() -> str:
    lines = [
        "# Output files",
        "",
        "Generated from the JSON schemas of the models that write and read each file",
        "(`model_json_schema` of pydantic). A reader of these files can validate them against",
        'the same schema: `python -c "from harness.verdict.summary import RunSummary; '
        'import json; print(json.dumps(RunSummary.model_json_schema()))"`.',
        "",
    ]
    return "\n".join(lines) + "\n" + "\n".join(json_file_section(f, m) for f, m in json_files())


def input_files() -> list[tuple[str, type[BaseModel]]]:
    from harness.campaign.sweep import Sweep
    from harness.estimation.envelope import Envelope
    from harness.falsify.spec import Spec

    return [("sweep file", Sweep), ("falsification spec", Spec), ("envelope", Envelope)]


def input_files_page() -> str:
    lines = [
        "# Input files",
        "",
        "Generated from the JSON schemas of the models that check each TOML file: a sweep",
        "(`harness batch`), a falsification spec (`harness falsify`) and an envelope",
        "(`harness estimate`, `harness validate --envelope`). A key outside these is refused with",
        "exit 2, naming the file and the key; the guides show each file with examples",
        "([batch](../guide/batch.md), [falsify](../guide/falsify.md),",
        "[estimate](../guide/estimate.md)). Keys that address the scenario (a sweep's `grid` and",
        "`random`, a spec's `space`, an envelope's `fixed` and `distributions`) take any",
        "[scenario key](scenario-keys.md).",
        "",
    ]
    return "\n".join(lines) + "\n" + "\n".join(json_file_section(f, m) for f, m in input_files())


# -- the trace -------------------------------------------------------------------------------


def trace_columns_page() -> str:
    from harness.sim import trace_schema as ts

    def table(columns: dict[str, str]) -> list[str]:
        rows = ["| column | meaning |", "|---|---|"]
        last = ""
        for name, meaning in columns.items():
            last = meaning or last  # a blank meaning is the row above's (a pair of columns)
            rows.append(f"| `{name}` | {_cell(meaning or last)} |")
        return [*rows, ""]

    return "\n".join(
        [
            "# Trace columns",
            "",
            "Generated from `harness/sim/trace_schema.py`. `trace.csv` has one row per control",
            "step and the same columns in every row: the base columns, the perception columns for",
            "the destination and each obstacle, one group per obstacle (`{name}` is the obstacle's",
            "name), then the plant's own and, with `navigation.model = \"filter\"`, the filter's.",
            "",
            "## Base",
            "",
            *table(ts.BASE_COLUMNS),
            "## Perception (per object: `dest` and each obstacle)",
            "",
            *table(ts.PERCEPTION_COLUMNS),
            "## Per obstacle",
            "",
            *table(ts.OBSTACLE_COLUMNS),
            "## JSBSim plant",
            "",
            *table(ts.JSBSIM_COLUMNS),
            "## Navigation filter",
            "",
            *table(ts.NAV_COLUMNS),
        ]
    )


PAGES: dict[str, Callable[[], str]] = {
    "reference/scenario-keys.md": scenario_keys_page,
    "reference/cli.md": cli_page,
    "reference/input-files.md": input_files_page,
    "reference/output-files.md": json_files_page,
    "reference/trace-columns.md": trace_columns_page,
}
