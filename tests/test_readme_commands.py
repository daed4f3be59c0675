"""Every command block of the README and ``docs/`` runs as written, twice in a row, in a fresh copy.

Blocks are found by their fences; a block is identified by its first line. Cheap blocks run in the
default suite, in-process (``main([...])``, ``python -c`` by ``exec``), in an empty folder; the others
run through bash in a copy of the repository's tracked files and are marked ``slow``. A block that is
not run says why in :data:`NOT_RUN`; a command whose refusal the text documents is listed in
:data:`REFUSED` with the line it must print. A new command block is run without editing this file.
"""

from __future__ import annotations

import glob
import io
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import pytest

from ctc.cli.main import main

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
COMMANDS = ("ctc ", ".venv/bin/ctc ", "python ", "python3 ", "kill ", "(command -v ")

NOT_RUN = {
    "python3 -m venv .venv && .venv/bin/pip install -q -e . && .venv/bin/ctc demo": "the full default demo (minutes of recording and processing); its parts run in tests/test_demo.py",
    "(command -v chromium >/dev/null || (apt-get update -q && apt-get install -y -q chromium chromium-driver)) && python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/ruff check . && .venv/bin/ruff format --check . && .venv/bin/lint-imports --no-cache && .venv/bin/pytest": "runs this test suite (after installing headless Chromium for the live view's browser tests)",
    "ctc fgen --rig rig.toml --resource ASRL/dev/ttyUSB1::INSTR": "needs the real function generator on a serial port",
    "ctc process /data/campaign --out /data/campaign/processed": "needs a dask.distributed scheduler with TLS certificates",
    "ctc sim serve --write-rig live.toml": "runs until Ctrl-C in its own terminal; the campaign blocks that use it run in test_record_a_campaign",
    "ctc sim serve --frame-source flame --write-rig live.toml": "runs until Ctrl-C in its own terminal; the campaign blocks that use it run in test_record_a_campaign",
    "ctc process . --config process.toml --out processed": "run by test_record_a_campaign (processes the recorded rehearsal)",
    "ctc acquire --config campaign.toml": "run by test_record_a_campaign (needs the served rig)",
    "ctc campaign status --config campaign.toml": "run by test_record_a_campaign",
    "ctc campaign run --config campaign.toml": "run by test_record_a_campaign",
    "ctc phantom-study --quick --out phantom-study": "the full study runs for hours; `--quick` and `--smoke` run in tests/test_phantom_study.py",
    "from analysis.modes import analyse_mode\n\nr = analyse_mode(pressure_pa": "a fragment: pressure_pa and the sensor angles come from a recording",
    "from acquisition.tuning import tune_forcing, drive_groups": "a fragment: the devices come from a rig",
    "from sim.serve import running_sim_rig, serving\n\nwith running_sim_rig(rig)": "a fragment (`...`)",
    "from instruments.camera import CameraSettings, check_capabilities, open_camera": "a fragment: the rig, clock, endpoint and run path come from a rig session",
    "from foundation.config import load_rig\nfrom instruments.tga1244 import TGA1244": "needs the real function generator (the VISA resource of `rig.toml`)",
    "from reconstruction.grid import Grid\nfrom sim.flame import phase_bin_truth": "a fragment: the served rig's model and a forced run's frame times and phases",
}
"""First-line prefixes of command blocks that are not run here, and why."""

REFUSED = {
    "ctc mfc --rig live-rig.toml --name fuel set 10": "fuel setpoint 10 SLPM refused: air flowing is",
}
"""Commands the text shows being refused: the one ``ctc: error:`` line they must print (exit 2)."""

REFUSED_AGAIN = {
    "ctc demo --smoke --compare-uncorrected --out demo-smoke": "is not empty (a demo records a fresh campaign",
}
"""Commands that refuse, with this line, to run a second time into what the first one wrote."""

SLOW = (
    "&",
    "tune-forcing",
    "demo ",
    "phantom-study",
    "self-calibrate",
    "ctc process",
    "calib ",
    "benchmarks/",
)
"""A block holding one of these runs for tens of seconds or more: marked slow."""


@dataclass(frozen=True)
class Block:
    where: str
    lang: str
    lines: tuple[str, ...]

    @property
    def first(self) -> str:
        return self.lines[0]


def _command_lines(text: str) -> list[str]:
    """The block's commands: continuations joined, comments and blank lines dropped."""
    joined = text.replace("\\\n", " ")
    lines = []
    for raw in joined.splitlines():
        line = raw.split("  #")[0].strip()
        if line and not line.startswith("#"):
            lines.append(line)
    return lines


def _blocks() -> list[Block]:
    found = []
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            where = f"{path.relative_to(REPO)}:{text[: m.start()].count(chr(10)) + 1}"
            if m.group(1) == "python" and m.group(2).startswith(("import ", "from ")):
                found.append(Block(where, "python", (m.group(2),)))
                continue
            lines = _command_lines(m.group(2))
            if (
                m.group(1) in ("bash", "sh", "")
                and lines
                and all(line.startswith(COMMANDS) for line in lines)
            ):
                found.append(Block(where, "shell", tuple(lines)))
    return found


BLOCKS = [b for b in _blocks() if not any(b.first.startswith(p) for p in NOT_RUN)]
SHELL = [b for b in BLOCKS if b.lang == "shell"]
CHEAP = [b for b in SHELL if not any(s in " ".join(b.lines) for s in SLOW)]
EXPENSIVE = [b for b in BLOCKS if b not in CHEAP]  # in document order


def test_the_blocks_are_found_and_every_skip_is_still_in_the_docs():
    every = _blocks()
    assert len(SHELL) >= 10 and len(EXPENSIVE) - len(SHELL) + len(CHEAP) >= 4 and CHEAP
    for prefix in NOT_RUN:
        assert any(b.first.startswith(prefix) for b in every), f"NOT_RUN names a block no doc has: {prefix}"
    for command in {**REFUSED, **REFUSED_AGAIN}:
        assert any(command in b.lines for b in every), f"REFUSED names a command no doc has: {command}"


def _in_process(line: str, cwd: Path) -> tuple[int, str]:
    """Run one simple command line in-process; returns (exit code, stderr)."""
    words = shlex.split(line)
    target = None
    if ">" in words:
        target = cwd / words[words.index(">") + 1]
        words = words[: words.index(">")]
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        if words[0] in ("python", "python3"):
            assert words[1] == "-c", line
            exec(compile(words[2], "<readme>", "exec"), {"__name__": "__readme__"})  # noqa: S102 - our README
            code = 0
        else:
            args = [a for w in words[1:] for a in (sorted(glob.glob(w)) if "*" in w else [w])]
            code = main(args)
    if target is not None:
        target.write_text(out.getvalue(), encoding="utf-8")
    return code, err.getvalue()


def _check(line: str, code: int, err: str) -> None:
    if line in REFUSED:
        lines = err.splitlines()
        assert code == 2 and len(lines) == 1 and REFUSED[line] in lines[0], err
    else:
        assert code == 0, f"{line!r} exited {code}: {err}"
    assert "Traceback" not in err


@pytest.mark.parametrize("block", CHEAP, ids=lambda b: b.where)
def test_cheap_command_blocks_run_twice_in_process(block, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        for line in block.lines:
            _check(line, *_in_process(line, tmp_path))


@pytest.fixture(scope="module")
def fresh_copy(tmp_path_factory) -> Path:
    """The repository's tracked files (as a fresh clone holds them), with the test run's venv."""
    root = tmp_path_factory.mktemp("clone")
    names = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    for name in filter(None, names.decode().split("\0")):
        if (REPO / name).is_file():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, root / name)
    (root / ".venv").symlink_to(Path(sys.executable).parents[1])
    return root


def _bash(script: str, cwd: Path, root: Path, timeout_s: float) -> subprocess.CompletedProcess:
    """``script`` run by bash in ``cwd`` with the copy at ``root`` first on the Python path."""
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        "PYTHONPATH": str(root),
    }
    prologue = "set -o errtrace\ntrap 'echo \"FAILED($?): $BASH_COMMAND\" >&2' ERR\n"
    return subprocess.run(["bash", "-c", prologue + script], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL)  # fmt: skip


def _failures(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("FAILED(")]


@pytest.mark.slow
@pytest.mark.parametrize("block", EXPENSIVE, ids=lambda b: b.where)
def test_expensive_blocks_run_twice_in_a_fresh_copy(block, fresh_copy):
    """In document order, in one copy: a block may use what an earlier one of its page wrote."""
    for again in (False, True):
        if block.lang == "python":
            result = subprocess.run([sys.executable, "-c", block.first], cwd=fresh_copy, capture_output=True,
                                    text=True, timeout=1800, env={**os.environ, "PYTHONPATH": str(fresh_copy)})  # fmt: skip
            assert result.returncode == 0, result.stderr[-3000:]
            continue
        result = _bash("\n".join(block.lines) + "\nwait\n", fresh_copy, fresh_copy, timeout_s=3600)
        allowed = {**REFUSED, **(REFUSED_AGAIN if again else {})}
        failed = [f for f in _failures(result.stderr) if not any(r in f for r in allowed)]
        assert failed == [] and "Traceback" not in result.stderr, result.stderr[-3000:]
        for command, line in allowed.items():
            if any(command in f for f in _failures(result.stderr)):
                assert "ctc: error: " in result.stderr and line in result.stderr, result.stderr[-3000:]


def _section_toml(heading: str) -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text[text.index(heading) :]
    return re.search(r"^```toml\n(.*?)^```", section, re.S | re.M).group(1)


@pytest.mark.slow
def test_record_a_campaign(fresh_copy):
    """README "Record a campaign": the served rig in the background, the plan, one view, status, the rest,
    then the processing and its score against the simulator's truth."""
    folder = fresh_copy / "rehearsal"
    folder.mkdir(exist_ok=True)
    (folder / "campaign.toml").write_text(_section_toml("## Record a campaign"), encoding="utf-8")
    script = "\n".join([
        "ctc sim serve --frame-source flame --write-rig live.toml --ready-file live.ready &",
        "ctc sim wait live.ready",
        "yes '' | ctc acquire --config campaign.toml --rig live.toml --view-angle-deg -30 --no-progress",
        "ctc campaign status --config campaign.toml --verify",
        "ctc campaign run --config campaign.toml --rig live.toml --yes --no-progress",
        "kill %1", "wait",
        "printf '[calibration]\\nplacement_origin_mm = [0.0, 25.0, 0.0]\\n' > process.toml",
        "ctc process . --config process.toml --out processed",
        "ctc sim truth-q . --results processed/results.h5 > truth-q.json",
    ])  # fmt: skip
    for _ in range(2):
        result = _bash(script, folder, fresh_copy, timeout_s=3600)
        assert _failures(result.stderr) == [] and "Traceback" not in result.stderr, result.stderr[-3000:]
    scores = json.loads((folder / "truth-q.json").read_text(encoding="utf-8"))
    assert scores["views_deg"] == [-30.0, 0.0, 30.0] and scores["q_mean"] > 0.65, scores


def test_the_processing_defaults_shown_in_the_docs_are_the_built_in_ones():
    import tomllib

    from reconstruction.pipeline.config import load_process_config

    text = (REPO / "docs" / "pipeline.md").read_text(encoding="utf-8")
    shown = tomllib.loads(re.search(r"Defaults:\n\n```toml\n(.*?)```", text, re.S).group(1))
    built_in = load_process_config(None).model_dump(mode="json")

    def compare(doc: dict, actual: dict, where: str) -> None:
        for key, value in doc.items():
            assert key in actual, f"{where}{key} is not a processing setting"
            if isinstance(value, dict):
                compare(value, actual[key], f"{where}{key}.")
            else:
                assert value == actual[key], (
                    f"{where}{key}: the docs say {value!r}, the default is {actual[key]!r}"
                )

    compare(shown, built_in, "")
