"""A scenario file that repeats one run alone: every key written out, the run's values and seed
in it, so `harness run FILE` flies it again (falsify's falsifying.toml, estimate's most_likely.toml)."""

from __future__ import annotations

from typing import Any

from harness.campaign.sweep import toml_value
from harness.config.scenario import load_scenario


def repeat_toml(scenario_spec: str, values: dict[str, Any], seed: int, name: str, header: list[str]) -> str:
    """The scenario of ``scenario_spec`` with ``values`` set and ``seed``, named ``name``, after the
    comment lines ``header`` (without their '# ')."""
    overrides = tuple(f"{k}={toml_value(v)}" for k, v in values.items())
    data = load_scenario(scenario_spec, overrides, seed).model_dump(mode="json")
    data["name"] = name[:64]
    lines = [f"# {line}" for line in header]
    tables, arrays = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            arrays.append((key, value))
        elif value is not None:
            lines.append(f"{key} = {toml_value(value)}")
    for key, table in tables:
        lines += ["", f"[{key}]", *(f"{k} = {toml_value(v)}" for k, v in table.items() if v is not None)]
    for key, items in arrays:
        for item in items:
            lines += ["", f"[[{key}]]", *(f"{k} = {toml_value(v)}" for k, v in item.items() if v is not None)]
    return "\n".join(lines) + "\n"
