"""``ctc tune-forcing``: tune the acoustic forcing to a target spin ratio and amplitude.

Prints one JSON object (``spin_ratio``, ``amplitude_pa``, ``iterations``, ``converged``, per channel
``amplitude_vpp`` and ``phase_deg``, and the paths written); writes a tuning run file and the setting
(TOML) for the sequencer. Exit code 0 when the target was reached, 1 when not (the best setting is
still saved and reported).

The generator and the pressure recorder come from :func:`build_forcing_output` and
:func:`build_pressure_recorder`. Today they support the in-process simulated annulus (``--sim``, or a
rig whose ``fgen.resource`` is ``sim://...``) through the adapters of :mod:`sim.forcing_adapters`;
the wire-level TGA1244 driver and the DAQ plug in there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from acquisition.forcing_setting import ForcingSetting, save_setting
from acquisition.protocols import ForcingOutput, PressureRecorder
from acquisition.tuning import TuningOptions, TuningTarget, drive_groups, tune_forcing
from acquisition.tuning_log import TuningRunLog
from acquisition.tuning_plot import plot_tuning
from ctc.cli.common import add_rig_options, print_json, resolve_rig, rig_source
from ctc.clock import Clock, ScaledClock, SystemClock
from ctc.config.rig import RigConfig
from ctc.errors import ConfigError
from ctc.runfile import RunWriter
from sim.forcing_adapters import SimForcingRig

SIM_PREFIX = "sim://"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tune-forcing", help="tune the speakers to a target spin ratio and mode amplitude"
    )
    parser.add_argument("--target-sr", type=float, required=True, help="target spin ratio, -1..1")
    parser.add_argument("--amplitude-pa", type=float, required=True, help="target sqrt(A+^2 + A-^2), Pa")
    parser.add_argument("--freq-hz", type=float, default=955.0, help="forcing frequency (default 955)")
    add_rig_options(parser)
    parser.add_argument("--hot", action="store_true", help="simulated rig only: the chamber is burning")
    parser.add_argument("--run-file", type=Path, default=Path("tuning/forcing.h5"), help="tuning run file")
    parser.add_argument(
        "--setting", type=Path, help="setting file (default: RUN_setting.toml beside the run file)"
    )
    parser.add_argument("--plot", type=Path, help="also write a PNG of SR and amplitude against record")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing complete run file")
    parser.add_argument("--probe-vpp", type=float, default=0.5, help="probe amplitude per channel (0.5)")
    parser.add_argument("--record-s", type=float, default=0.5, help="pressure record per step, s (0.5)")
    parser.add_argument("--settle-s", type=float, default=0.2, help="wait after each change, s (0.2)")
    parser.add_argument("--max-iterations", type=int, default=10, help="records allowed, probes included")
    parser.add_argument("--leave-on", action="store_true", help="leave the best setting on (default: off)")
    parser.set_defaults(func=run)


def build_sim(rig: RigConfig, args: argparse.Namespace) -> tuple[SimForcingRig | None, Clock]:
    """The in-process simulated annulus when the rig's generator is ``sim://...``, and the clock."""
    if not rig.fgen.resource.startswith(SIM_PREFIX):
        if args.hot:
            raise ConfigError("--hot applies to the simulated rig only (fgen.resource = 'sim://...')")
        return None, SystemClock()
    clock = ScaledClock(rig.sim.clock_speed if rig.sim is not None else 20.0)
    sim = SimForcingRig.from_rig(rig, clock)
    sim.acoustics.hot = args.hot
    return sim, clock


def build_forcing_output(rig: RigConfig, sim: SimForcingRig | None) -> ForcingOutput:
    """The generator: the simulated one for a ``sim://`` resource."""
    if sim is not None:
        return sim.output
    raise ConfigError(
        f"fgen.resource = {rig.fgen.resource!r}: tune-forcing drives the in-process simulator only "
        "('sim://tga1244'); the TGA1244 driver is not wired in yet"
    )


def build_pressure_recorder(rig: RigConfig, sim: SimForcingRig | None) -> PressureRecorder:
    """The pressure recorder: the simulated sensors for a simulated rig."""
    if sim is not None:
        return sim.recorder
    raise ConfigError(
        f"daq.backend = {rig.daq.backend!r}: tune-forcing records from the in-process simulator only; "
        "the DAQ recorder is not wired in yet"
    )


def run(args: argparse.Namespace) -> int:
    rig = resolve_rig(args)
    target = TuningTarget(args.target_sr, args.amplitude_pa, args.freq_hz)
    options = TuningOptions(
        max_amplitude_vpp=rig.fgen.limits.max_amplitude_vpp,
        probe_vpp=args.probe_vpp,
        record_s=args.record_s,
        settle_s=args.settle_s,
        max_iterations=args.max_iterations,
        leave_on=args.leave_on,
    )
    sim, clock = build_sim(rig, args)
    output = build_forcing_output(rig, sim)
    recorder = build_pressure_recorder(rig, sim)
    run_toml = "\n".join(
        [
            "[tuning]",
            f"target_sr = {target.spin_ratio!r}",
            f"amplitude_pa = {target.amplitude_pa!r}",
            f"freq_hz = {target.freq_hz!r}",
            f"probe_vpp = {options.probe_vpp!r}",
            f"record_s = {options.record_s!r}",
            f"settle_s = {options.settle_s!r}",
            f"max_iterations = {options.max_iterations}",
            f"hot = {'true' if args.hot else 'false'}",
        ]
    )
    with RunWriter(
        args.run_file,
        "tuning",
        rig_toml=rig_source(args).read_text(encoding="utf-8"),
        run_toml=run_toml + "\n",
        overwrite=args.overwrite,
    ) as writer:
        result = tune_forcing(
            output, recorder, drive_groups(rig.speakers), target, clock, options, TuningRunLog(writer)
        )
    condition = ("hot" if args.hot else "cold") if sim is not None else ""
    setting_path = args.setting or args.run_file.with_name(args.run_file.stem + "_setting.toml")
    save_setting(setting_path, ForcingSetting.from_result(result, condition))
    report = result.to_json() | {"run_file": str(args.run_file), "setting_file": str(setting_path)}
    if args.plot is not None:
        label = f"target SR {target.spin_ratio:+.2f}, {target.amplitude_pa:g} Pa"
        report["plot"] = str(plot_tuning({label: result}, args.plot))
    print_json(report)
    return 0 if result.converged else 1
