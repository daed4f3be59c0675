"""Entry point of the ``ctc`` console script."""

from __future__ import annotations

import argparse
import functools
import importlib
import logging
import os
import pkgutil
import sys
import traceback
from collections.abc import Sequence
from types import ModuleType

import ctc
import ctc.cli
from ctc.cli.arguments import output_file
from foundation.errors import CtcError, UsageError

NOT_SUBCOMMANDS = {"arguments", "common", "main"}
"""Modules of ``ctc.cli`` that are helpers, not subcommands."""


def subcommand_modules() -> list[ModuleType]:
    """Every module of ``ctc.cli`` with a ``register(subparsers)`` function, by name.

    A new subcommand is a new module in ``ctc/cli/``; nothing else needs editing.
    """
    modules = []
    for info in sorted(pkgutil.iter_modules(ctc.cli.__path__), key=lambda m: m.name):
        if info.name in NOT_SUBCOMMANDS or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"ctc.cli.{info.name}")
        if hasattr(module, "register"):
            modules.append(module)
    return modules


class CtcArgumentParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are :class:`UsageError` (one ``ctc: error:`` line, exit 2).

    Subparsers are made by the same class, so every subcommand reports alike.
    """

    def error(self, message: str):  # noqa: D102 - argparse's hook
        command = self.prog.removeprefix("ctc").strip()
        raise UsageError(f"{command}: {message}" if command else message)


@functools.cache
def build_parser() -> argparse.ArgumentParser:
    """The ``ctc`` argument parser with every subcommand registered (built once per process)."""
    parser = CtcArgumentParser(
        prog="ctc",
        description="Computed Tomography of Chemiluminescence on an annular combustor rig.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {ctc.__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument(
        "--log-file",
        type=output_file,
        metavar="PATH",
        help="also write the log (and the traceback of an error) to this file",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in subcommand_modules():
        module.register(subparsers)
    return parser


def configure_logging(verbosity: int, log_file: str | None) -> None:
    """Log to stderr (warnings by default) and optionally to a file (always info and above)."""
    level = logging.WARNING - 10 * min(verbosity, 2)
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    handlers[0].setLevel(level)
    if log_file:
        file_handler = logging.FileHandler(log_file, encoding="utf-8")
        file_handler.setLevel(min(level, logging.INFO))
        handlers.append(file_handler)
    logging.basicConfig(
        level=min(level, logging.INFO if log_file else level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        handlers=handlers,
        force=True,
    )
    # pyvisa warns about resource classes before its open fails; the failure is our one line
    logging.getLogger("pyvisa").setLevel(logging.ERROR if verbosity == 0 else logging.NOTSET)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ctc``; returns the exit code (0 ok, 1 a check failed, 2 an error, 130 interrupted).

    Every error ends as ``ctc: error: ...`` lines on stderr (one per problem) and exit code 2; the
    traceback is shown with ``--verbose`` and written to ``--log-file``.
    """
    parser = build_parser()
    verbose = 0
    try:
        args = parser.parse_args(argv)
        verbose = args.verbose
        configure_logging(args.verbose, args.log_file)
        return int(args.func(args) or 0)
    except CtcError as exc:
        _report(str(exc), exc, verbose)
        return 2
    except KeyboardInterrupt:
        print("ctc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Exception as exc:  # a condition no command checked for: still one line, never a traceback
        _report(describe_unexpected(exc), exc, verbose)
        return 2


def describe_unexpected(exc: Exception) -> str:
    """One line for an exception that is not a :class:`CtcError`, naming the file when it is known."""
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    if isinstance(exc, UnicodeDecodeError):
        return f"a file is not UTF-8 text (byte {exc.start}: {exc.reason})"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"unexpected {type(exc).__name__}: {text} (run with --verbose for the traceback)"


def _report(message: str, exc: BaseException, verbose: int) -> None:
    for line in message.splitlines() or [type(exc).__name__]:
        print(f"ctc: error: {line}", file=sys.stderr)
    if verbose:
        traceback.print_exception(exc, file=sys.stderr)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(
                logging.makeLogRecord(
                    {"name": "ctc", "levelno": logging.ERROR, "levelname": "ERROR", "msg": message,
                     "exc_info": (type(exc), exc, exc.__traceback__)}
                )
            )  # fmt: skip


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
