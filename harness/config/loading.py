"""One loader for the harness's TOML inputs (scenarios, sweeps, falsification specs): a built-in
name or a file path, parsed, validated against a model, every error a ScenarioError naming the
file, the key and what was expected."""

from __future__ import annotations

import difflib
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, get_args

from pydantic import ValidationError


class ScenarioError(ValueError):
    """Bad scenario input: names the source (file or --set), the key and what was expected."""

    def __init__(self, source: str, key: str | None, message: str):
        self.source, self.key, self.message = source, key, message
        where = f"{source}: key '{clip(key)}'" if key else source
        super().__init__(f"{where}: {message}")


def clip(text: str, limit: int = 200) -> str:
    """Echoed input, cut: a message names what was wrong, it does not repeat 50 MB of it."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


PYDANTIC_WRAPPER = re.compile(r"[a-z-]+\[.*\]")  # "function-after[_ordered(), Interval]", ...


def builtin_names(package: str, folder: str) -> list[str]:
    """The built-in files of a kind: the TOML files in PACKAGE/FOLDER, by name."""
    files = resources.files(package).joinpath(folder).iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


def _missing(kind: str, names: list[str]) -> str:
    # a scenario's wording is the older one: kept as users and tests read it
    what = "no such file, and not a built-in scenario" if kind == "scenario" else f"no such {kind} file"
    return f"{what} (built-ins: {', '.join(names)})"


def _read(path: Path, kind: str) -> str:
    source = str(path)
    if kind == "scenario":  # its wording, as for _missing
        try:
            return path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(source, None, f"cannot read: {exc}") from None
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(source, None, "not a text file: expected TOML in UTF-8") from None
    except OSError as exc:
        raise ScenarioError(source, None, f"cannot read: {exc.strerror or exc}") from None


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """TOML text as a dict; ScenarioError naming `source` where it is malformed."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, None, f"malformed TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(source, None, "malformed TOML: nested too deeply") from None


def locate(spec: str, package: str, folder: str, kind: str) -> tuple[str, Path | None, str]:
    """(source label, the folder relative paths in it are taken from: None for a built-in, its
    text) of a built-in name in PACKAGE/FOLDER or a file path."""
    names = builtin_names(package, folder)
    if spec in names:
        return (
            f"built-in {kind} '{spec}'",
            None,
            resources.files(package).joinpath(folder, f"{spec}.toml").read_text(),
        )
    path = Path(spec)
    if not path.is_file():
        raise ScenarioError(str(path), None, _missing(kind, names))
    return str(path), path.parent, _read(path, kind)


def load_toml(spec: str, package: str, folder: str, kind: str) -> tuple[dict[str, Any], str, Path | None]:
    """(data, source label, base folder) of a built-in name in PACKAGE/FOLDER or a TOML path."""
    source, base, text = locate(spec, package, folder, kind)
    return parse_toml(text, source), source, base


def error_key(loc: tuple) -> str | None:
    """The dotted key a user wrote, from a pydantic error's location: without the names of union
    members (capitalised: "Interval") and of validator wrappers, which are pydantic's, not theirs."""
    parts = [str(p) for p in loc if not (str(p)[:1].isupper() or PYDANTIC_WRAPPER.fullmatch(str(p)))]
    return ".".join(parts) or None


def describe_error(err: dict) -> str:
    """What was expected, from a pydantic error, with what was given (cut short)."""
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return "unknown key"
    if "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], dict):
        return f"{clip(msg)}; got {clip(repr(err['input']))}"
    return msg


def known_keys(model, loc: tuple) -> list[str]:
    """The keys the section at ``loc`` (a pydantic error's location, the unknown key last)
    takes: the fields of the model reached through its nested models (list indices and union
    members passed over); [] where the path leaves the models."""
    node = model
    for part in loc[:-1]:
        if isinstance(part, int) or str(part)[:1].isupper() or PYDANTIC_WRAPPER.fullmatch(str(part)):
            continue
        fields = getattr(node, "model_fields", None)
        if not fields or part not in fields:
            return []
        node = _model_in(fields[part].annotation)
        if node is None:
            return []
    return sorted(getattr(node, "model_fields", {}))


def _model_in(annotation):
    """The pydantic model an annotation holds (itself, or inside tuple[...], X | None, ...)."""
    if isinstance(annotation, type) and hasattr(annotation, "model_fields"):
        return annotation
    for arg in get_args(annotation):
        if (found := _model_in(arg)) is not None:
            return found
    return None


def suggestion(model, loc: tuple) -> str:
    """'; did you mean 'wind.speed_mps'?' for an unknown key close to known ones (difflib), or ''."""
    keys = known_keys(model, loc)
    close = difflib.get_close_matches(str(loc[-1]), keys, n=3, cutoff=0.6)
    if not close:
        return f"; expected one of {', '.join(keys)}" if 0 < len(keys) <= 12 else ""
    prefix = error_key(loc[:-1])
    named = [f"'{prefix}.{k}'" if prefix else f"'{k}'" for k in close]
    return f"; did you mean {' or '.join(named)}?"


def validate(model, data: dict, source: str):
    """`model` validated from `data`; its first error as a ScenarioError naming the key (an
    unknown key with the closest known ones)."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        message = describe_error(err)
        if err["type"] == "extra_forbidden" and err["loc"]:
            message += suggestion(model, err["loc"])
        raise ScenarioError(source, error_key(err["loc"]), message) from None


def load_model(spec: str, package: str, folder: str, kind: str, model):
    """(validated model, source label, base folder) of a built-in name or a TOML path."""
    data, source, base = load_toml(spec, package, folder, kind)
    return validate(model, data, source), source, base
