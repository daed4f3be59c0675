"""Options and helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ctc.config import RigConfig, default_sim_rig, default_sim_rig_path, load_rig
from ctc.errors import ConfigError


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
    """Machine-readable output: one JSON object on stdout."""
    json.dump(obj, sys.stdout, indent=None, sort_keys=False, default=_json_default)
    sys.stdout.write("\n")
    sys.stdout.flush()


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
