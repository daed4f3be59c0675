"""Generate the rig-config reference (``docs/rig-config.md``) from the schema itself."""

from __future__ import annotations

import typing

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from foundation.config.loader import _unwrap
from foundation.config.rig import RigConfig

INTRO = """# Rig configuration reference

A rig file is TOML. Every table and key below is optional unless marked *required*; unknown keys are
refused. Start from the embedded simulated rig: `ctc rig show > my-rig.toml`, then
`ctc rig check --rig my-rig.toml`. This page is generated from the schema
(`ctc rig reference > docs/rig-config.md`); a test keeps it current.
"""


def _type_name(annotation: typing.Any) -> str:
    text = getattr(annotation, "__name__", None) if not typing.get_args(annotation) else None
    return text or str(annotation).replace("typing.", "").replace("foundation.config.", "")


def _section(model: type[BaseModel], prefix: str, out: list[str]) -> None:
    out += [f"## `[{prefix}]`", "", (model.__doc__ or "").strip().splitlines()[0], ""]
    out += ["| key | type | default | meaning |", "| --- | --- | --- | --- |"]
    nested: list[tuple[str, type[BaseModel]]] = []
    for name, field in model.model_fields.items():
        inner = _unwrap(field.annotation)
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            origin = typing.get_origin(field.annotation)
            if origin is dict:
                nested.append((f"{prefix}.<name>", inner))
            elif origin is list:
                nested.append((f"[{prefix}.{name}]", inner))
            else:
                nested.append((f"{prefix}.{name}" if prefix else name, inner))
            continue
        if field.default is PydanticUndefined and field.default_factory is None:
            default = "*required*"
        else:
            default = f"`{field.get_default(call_default_factory=True)!r}`"
        out.append(f"| `{name}` | `{_type_name(field.annotation)}` | {default} | {field.description or ''} |")
    out.append("")
    for sub_prefix, sub in nested:
        _section(sub, sub_prefix, out)


def markdown_reference() -> str:
    """The reference page as Markdown."""
    out = [INTRO]
    top: list[tuple[str, type[BaseModel]]] = []
    rows = ["## Top level", "", "| key | type | default | meaning |", "| --- | --- | --- | --- |"]
    for name, field in RigConfig.model_fields.items():
        inner = _unwrap(field.annotation)
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            origin = typing.get_origin(field.annotation)
            label = f"{name}.<name>" if origin is dict else (f"[{name}]" if origin is list else name)
            top.append((label, inner))
        else:
            rows.append(f"| `{name}` | `{_type_name(field.annotation)}` | `{field.default!r}` | |")
    out += rows + [""]
    for label, model in top:
        _section(model, label, out)
    return "\n".join(out)
