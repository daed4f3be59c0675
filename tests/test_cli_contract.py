"""The command-line contract, from the parser itself: every option of every subcommand is walked.

A wrong value gives exit code 2 and one line ``ctc: error: ...`` naming the option and the value, and
an accepted number that means a physical quantity is finite (timeouts and durations also positive).
A new option is covered here without writing a test for it.
"""

from __future__ import annotations

import argparse
import io
import math
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctc.cli import arguments
from ctc.cli.main import build_parser, main

REPO = Path(__file__).resolve().parents[1]

FREE_TEXT = {
    "--plate": "a plate spec name, refused by name when unknown (reconstruction.calibration.plate_by_name)",
    "--resource": "a VISA resource string, refused by the VISA layer when it cannot be opened",
    "--port": "a serial port path, refused by the transport when it cannot be opened",
    "--name": "an MFC name, refused with the rig's list of names",
    "NAME": "a gas name or Alicat index, refused by the driver with the allowed names",
    "PATH": "`ctc sim wait`'s ready file: it need not exist yet (the wait is for it to appear)",
    "--rig": "a rig file, read by foundation.config.load_rig (missing, a directory, not UTF-8, not TOML: one line)",
}
"""Options whose values are checked where they are used, not by an argument type (and why)."""

PHYSICAL_SUFFIXES = (
    "_s",
    "_hz",
    "_vpp",
    "_pa",
    "_mm",
    "_deg",
    "_slpm",
    "_px",
    "_per_mm",
    "_m_s",
    "_sr",
    "phi",
)
TIME_SUFFIX = "_s"
WAITS = {"settle_s"}
"""Times that may be zero (a wait after a change); every other time (timeouts, durations) is positive."""


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, (*path, name))


def _value_options() -> list[tuple[tuple[str, ...], argparse.Action]]:
    """(command words, action) of every option and positional that takes a value."""
    found = []
    for path, parser in _commands(build_parser()):
        for action in parser._actions:
            if action.nargs == 0 or isinstance(
                action, argparse._SubParsersAction | argparse._HelpAction | argparse._VersionAction
            ):
                continue
            found.append((path, action))
    return found


OPTIONS = _value_options()
VALIDATED = [(path, a) for path, a in OPTIONS if getattr(a.type, "__module__", None) == arguments.__name__]


def _label(action: argparse.Action) -> str:
    return action.option_strings[-1] if action.option_strings else (action.metavar or action.dest)


def _argv(path: tuple[str, ...], action: argparse.Action, value: str) -> list[str]:
    """The command line giving ``value`` (as many times as the option takes values)."""
    if action.option_strings and action.nargs is None:
        return [*path, f"{action.option_strings[-1]}={value}"]
    count = action.nargs if isinstance(action.nargs, int) else 1
    return [*path, *action.option_strings[-1:], *[value] * count]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _physical(action: argparse.Action) -> bool:
    return action.dest.endswith(PHYSICAL_SUFFIXES)


def test_every_value_option_is_checked_by_an_argument_type_or_choices():
    unchecked = [
        (" ".join(path), _label(a))
        for path, a in OPTIONS
        if a.choices is None
        and getattr(a.type, "__module__", None) != arguments.__name__
        and _label(a) not in FREE_TEXT
    ]
    assert unchecked == []
    assert len(VALIDATED) > 60  # the walk really found the tree


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "NaN", "x", ""])
def test_a_physical_quantity_is_never_accepted_as_a_non_finite_number(value):
    for _path, action in OPTIONS:
        if not _physical(action) or action.type is None or action.choices is not None:
            continue
        with pytest.raises(argparse.ArgumentTypeError):
            action.type(value)
        if action.dest.endswith(TIME_SUFFIX) and action.dest not in WAITS:  # timeouts, durations: > 0
            for wrong in ("0", "-1", "-0.5"):
                with pytest.raises(argparse.ArgumentTypeError):
                    action.type(wrong)


NASTY = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "", "0", "-1", "1.5", "x", "AB", "a", "1", "65536",
                     "12345", "/", ".", "/nonexistent/dir/x", "/etc/hostname", "/dev/null", "h:0", "tcp://h:1@127.0.0.1"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=6),
)  # fmt: skip


@settings(max_examples=150)
@given(option=st.sampled_from(VALIDATED), value=NASTY)
def test_a_wrong_value_is_one_line_naming_the_option_and_the_value(option, value):
    path, action = option
    if not action.option_strings and value.startswith("-"):
        value = "./" + value  # a positional starting with '-' would read as an option
    try:
        parsed = action.type(value)
    except argparse.ArgumentTypeError:
        code, out, err = _run(_argv(path, action, value))
        lines = err.splitlines()
        assert code == 2 and out == ""
        assert len(lines) == 1 and lines[0].startswith("ctc: error: "), err
        assert _label(action) in lines[0], lines[0]
        if action.nargs is None or not value.startswith("-"):  # else argparse reads '-x' as an option
            assert repr(value) in lines[0], lines[0]
        return
    if isinstance(parsed, float):
        assert math.isfinite(parsed)
        bounds = getattr(action.type, "bounds", None)
        if bounds is not None:
            _, low, high, open_low = bounds
            assert low is None or (parsed > low if open_low else parsed >= low)
            assert high is None or parsed <= high
        if action.dest.endswith(TIME_SUFFIX) and action.dest not in WAITS:
            assert parsed > 0


def test_usage_errors_are_one_line(capsys):
    assert main(["selfcheck"]) == 2
    assert capsys.readouterr().err == "ctc: error: selfcheck: one of the arguments --rig --sim is required\n"
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "invalid choice: 'no-such-command'" in err[0]


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["fgen", "--resource", "nonsense", "off"], "fgen.resource = 'nonsense': cannot open it"),
        (
            ["calib", "repeatability", "nope.npy", "--out", "o"],
            "calib repeatability: argument IMAGE_OR_RUN: 'nope.npy': no such file",
        ),
        (["mfc", "--sim", "--name", "nope", "read"], "--name 'nope': the rig's MFCs are air1, air2, fuel"),
    ],
)
def test_free_text_values_are_refused_where_they_are_used(argv, expected, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith(f"ctc: error: {expected}")


def test_log_file_in_a_missing_folder_or_a_directory_is_refused(tmp_path, capsys):
    assert main(["--log-file", str(tmp_path), "rig", "show"]) == 2
    assert "argument --log-file" in capsys.readouterr().err
    (tmp_path / "f").write_text("")
    assert main(["--log-file", str(tmp_path / "f" / "x.log"), "rig", "show"]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err


def test_verbose_and_log_file_show_the_traceback(tmp_path, capsys):
    log = tmp_path / "ctc.log"
    argv = ["mfc", "--port", str(tmp_path / "no-such-tty"), "read"]
    assert main(argv) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert main(["-v", "--log-file", str(log), *argv]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("ctc: error: Alicat: cannot open serial port")
        and "Traceback (most recent call last)" in err
    )
    assert "Traceback (most recent call last)" in log.read_text(encoding="utf-8")


def test_no_traceback_reaches_stderr_of_the_console_script():
    argv = ["mfc", "--port", "/dev/null", "--timeout-s", "nan", "read"]  # nan once hung on a silent port
    result = subprocess.run([sys.executable, "-m", "ctc", *argv], cwd=REPO, capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr == "ctc: error: mfc: argument --timeout-s: 'nan': must be a finite number\n"


def test_a_client_killed_mid_reply_prints_no_traceback_in_the_server(capfd):
    """``ctc sim serve`` once printed a BrokenPipeError traceback when a client went away."""
    import socket
    import time

    from foundation.simlink import SimLinkServer

    def big(params, payload):
        time.sleep(0.3)  # the client is gone by now
        return {}, b"\0" * (8 << 20)

    server = SimLinkServer().start()
    server.register("big", big)
    try:
        for _ in range(3):
            client = socket.create_connection(server.address)
            client.sendall(b'{"method": "big", "params": {}, "payload": 0}\n')
            client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\1\0\0\0\0\0\0\0")  # reset on close
            client.close()
        time.sleep(1.0)  # the replies are written into closed sockets meanwhile
        ok = socket.create_connection(server.address)  # the server still serves
        ok.sendall(b'{"method": "none", "params": {}, "payload": 0}\n')
        assert b"unknown method" in ok.recv(200)
        ok.close()
    finally:
        server.close()
    assert "Traceback" not in capfd.readouterr().err
