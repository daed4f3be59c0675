"""Reading rig files and turning validation errors into one-line messages."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from foundation.config.rig import RigConfig
from foundation.errors import ConfigError

_DEFAULT_SIM_RIG = "sim_rig.toml"


def format_validation_error(source: str, error: ValidationError, model: type[BaseModel]) -> str:
    """One line per problem: ``source: key.path = value: what is allowed``."""
    lines = []
    for item in error.errors(include_url=False):
        key = ".".join(str(part) for part in item["loc"]) or "(top level)"
        kind = item["type"]
        if kind == "extra_forbidden":
            parent = _model_at(model, item["loc"][:-1])
            allowed = f" (allowed: {', '.join(parent.model_fields)})" if parent is not None else ""
            lines.append(f"{source}: unknown key {key!r}{allowed}")
            continue
        message = item["msg"].removeprefix("Value error, ")
        if kind == "missing":
            table = _model_at(model, item["loc"])
            what = (
                f"required table [{key}] is missing"
                if table is not None
                else f"{key}: required key is missing"
            )
            lines.append(f"{source}: {what}")
        elif not item["loc"]:  # the rig-wide rules: each line names its keys
            lines += [f"{source}: {line}" for line in message.splitlines()]
        elif isinstance(item["input"], dict):  # a rule across a whole table: the message names the keys
            lines.append(f"{source}: {key}: {message}")
        else:
            lines.append(f"{source}: {key} = {item['input']!r}: {message}")
    return "\n".join(lines)


def _model_at(model: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The section model found by following ``loc`` from ``model`` (None when it is not a model)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        field = current.model_fields.get(str(part))
        if field is None:
            # a dict entry (e.g. mfc.<name>): the value type is the model
            args = getattr(current, "__args__", ())
            current = args[-1] if args else current
            continue
        current = _unwrap(field.annotation)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def _unwrap(annotation: Any) -> Any:
    """The model inside ``X | None``, ``list[X]`` or ``dict[str, X]``."""
    for arg in getattr(annotation, "__args__", ()) or ():
        inner = _unwrap(arg)
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            return inner
    return annotation


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text; a syntax error becomes a :class:`ConfigError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None


def validate(model: type[BaseModel], data: dict[str, Any], source: str) -> Any:
    """Validate ``data`` against ``model``; errors become a :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc, model)) from None


def read_text(path: str | Path, what: str) -> str:
    """Read a configuration file; a missing or unreadable file is a :class:`ConfigError`."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8 by definition (TOML 1.0, "Spec")
        raise ConfigError(
            f"cannot read {what} {str(path)!r}: byte {exc.start} is not UTF-8 (TOML files must be UTF-8; "
            "re-save it as UTF-8 without BOM)"
        ) from None


def load_rig_text(text: str, source: str = "<rig>") -> RigConfig:
    """Validate a rig config given as TOML text; an empty file is refused (it holds no limits)."""
    data = parse_toml(text, source)
    if not data:
        raise ConfigError(
            f"{source}: the rig file is empty: a rig needs its MFCs ([mfc.<name>], air and fuel), [safety] "
            "and [speakers] at least (start from `ctc rig show`)"
        )
    return validate(RigConfig, data, source)


def load_rig(path: str | Path) -> RigConfig:
    """Read and validate the rig file at ``path``."""
    return load_rig_text(read_text(path, "rig config"), str(path))


def default_sim_rig_path() -> Path:
    """Path of the embedded default simulated rig file."""
    return Path(str(resources.files("foundation") / "data" / _DEFAULT_SIM_RIG))


def default_sim_rig() -> RigConfig:
    """The embedded default simulated rig (the facts of docs/conventions.md)."""
    return load_rig(default_sim_rig_path())
