"""Options and helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from foundation.config import RigConfig, default_sim_rig, default_sim_rig_path, load_rig
from foundation.errors import ConfigError


def add_rig_options(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--rig RIG.toml`` or ``--sim`` (the embedded default simulated rig)."""
    group = parser.add_mutually_exclusive_group(required=required)
    group.add_argument("--rig", type=Path, metavar="RIG.toml", help="rig configuration file")
    group.add_argument("--sim", action="store_true", help="use the embedded default simulated rig")


def resolve_rig(args: argparse.Namespace) -> RigConfig:
    """The rig config chosen by ``--rig``/``--sim``."""
    if getattr(args, "sim", False):
        return default_sim_rig()
    if getattr(args, "rig", None) is not None:
        return load_rig(args.rig)
    raise ConfigError("choose a rig: --rig RIG.toml or --sim")


def rig_source(args: argparse.Namespace) -> Path:
    """Path of the rig file chosen by ``--rig``/``--sim``."""
    return default_sim_rig_path() if getattr(args, "sim", False) else Path(args.rig)


def print_json(obj: Any) -> None:
    """Machine-readable output: one strict JSON object on stdout (a NaN or infinity is ``null``)."""
    json.dump(_strict(obj), sys.stdout, indent=None, sort_keys=False, allow_nan=False)
    sys.stdout.write("\n")
    sys.stdout.flush()


def _strict(value: Any) -> Any:
    """``value`` as plain JSON types; non-finite numbers become None (RFC 8259 has no NaN)."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, bool | int | str) or value is None:
        return value
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _strict(value.tolist())
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
