"""``ctc tune-forcing``: tune the acoustic forcing to a target spin ratio and amplitude.

Prints one JSON object (``spin_ratio``, ``amplitude_pa``, ``iterations``, ``converged``, per channel
``amplitude_vpp`` and ``phase_deg``, and the paths written); writes a tuning run file and the setting
(TOML) for the sequencer. Exit code 0 when the target was reached, 1 when not (the best setting is
still saved and reported).

The generator is the TGA1244 driver on ``fgen.resource`` (phases locked to the master channel) and
the pressures come from the DAQ on the Kulite chain (:class:`acquisition.pressure_recorder.
DaqPressureRecorder`), the same for a real rig and a simulated one: ``--sim`` (or any rig with
``sim://`` endpoints) starts the simulated rig in this process first (:mod:`ctc.live_endpoints`); a rig file
written by ``ctc sim serve --write-rig`` is used as is. The tuning's amplitude limit is the driver's
``amplitude_limit_vpp`` (``fgen.limits``, or the unverified ceiling when the load and unit could not be
read back).

``--hot``: the chamber is burning. On a real rig the operator has lit it and the flag labels the
setting ``hot``. On the embedded simulated rig it sets ``sim.chamber_hot`` (the simulated acoustics
are hot without lighting the flame). A simulated rig served by another process must have been started
hot (``[sim] chamber_hot = true``) or have its flame lit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from acquisition.forcing_setting import ForcingSetting, save_setting
from acquisition.instrument_snapshot import write_snapshot
from acquisition.live import ForcingTap, publish_pressure
from acquisition.tuning import TuningOptions, TuningTarget, drive_groups, tune_forcing
from acquisition.tuning_log import TuningRunLog
from acquisition.tuning_plot import plot_tuning
from ctc.cli.arguments import bounded, non_negative_float, output_file, positive_float, positive_int
from ctc.cli.common import add_rig_options, print_json, resolve_rig, rig_source
from ctc.cli.live_options import add_live_options, live_view
from ctc.live_endpoints import live_rig, needs_embedded_sim, rig_clock
from ctc.rig_session import forcing_devices
from foundation.config.rig import RigConfig
from foundation.errors import ConfigError, SafetyError
from foundation.runfile import RunWriter


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tune-forcing", help="tune the speakers to a target spin ratio and mode amplitude"
    )
    parser.add_argument(
        "--target-sr", type=bounded(float, -1.0, 1.0), required=True, help="target spin ratio, -1..1"
    )
    parser.add_argument(
        "--amplitude-pa", type=positive_float, required=True, help="target sqrt(A+^2 + A-^2), Pa"
    )
    parser.add_argument(
        "--freq-hz", type=positive_float, default=955.0, help="forcing frequency (default 955)"
    )
    add_rig_options(parser)
    parser.add_argument(
        "--hot",
        action="store_true",
        help="the chamber is burning (embedded simulated rig: sets sim.chamber_hot; real rig: a label)",
    )
    parser.add_argument(
        "--run-file", type=output_file, default=Path("tuning/forcing.h5"), help="tuning run file"
    )
    parser.add_argument(
        "--setting", type=output_file, help="setting file (default: RUN_setting.toml beside the run file)"
    )
    parser.add_argument(
        "--plot", type=output_file, help="also write a PNG of SR and amplitude against record"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing complete run file")
    parser.add_argument(
        "--probe-vpp", type=positive_float, default=0.5, help="probe amplitude per channel (0.5)"
    )
    parser.add_argument(
        "--record-s", type=positive_float, default=0.5, help="pressure record per step, s (0.5)"
    )
    parser.add_argument(
        "--settle-s", type=non_negative_float, default=0.2, help="wait after each change, s (0.2)"
    )
    parser.add_argument(
        "--max-iterations", type=positive_int, default=10, help="records allowed, probes included"
    )
    parser.add_argument("--leave-on", action="store_true", help="leave the best setting on (default: off)")
    add_live_options(parser)
    parser.set_defaults(func=run)


def apply_hot(rig: RigConfig, hot: bool) -> RigConfig:
    """The rig to start for ``--hot``: the embedded simulated rig gets ``sim.chamber_hot = true``."""
    if not hot or rig.sim is None:
        return rig
    if needs_embedded_sim(rig):
        return rig.model_copy(update={"sim": rig.sim.model_copy(update={"chamber_hot": True})})
    if not rig.sim.chamber_hot:
        raise ConfigError(
            "--hot on a simulated rig served by another process: sim.chamber_hot = false in this rig "
            "file; start `ctc sim serve` with a rig whose [sim] has chamber_hot = true"
        )
    return rig


def run(args: argparse.Namespace) -> int:
    rig = apply_hot(resolve_rig(args), args.hot)
    refused = rig.safety.pressure_target_problem("--amplitude-pa", args.amplitude_pa)
    if refused is not None:
        raise SafetyError(refused)
    target = TuningTarget(args.target_sr, args.amplitude_pa, args.freq_hz)
    clock = rig_clock(rig)
    with (
        live_view(args, rig, f"tune-forcing {rig.name}") as feed,
        live_rig(rig, clock) as live,
        forcing_devices(live) as (output, recorder),
    ):
        if feed is not None:
            output = ForcingTap(output, feed)
            recorder.on_pressure = lambda block: publish_pressure(feed, rig, block, recorder.sample_rate_hz)
            feed.set(
                "step",
                {
                    "name": f"tune the forcing to SR {target.spin_ratio:+.2f}, {target.amplitude_pa:g} Pa",
                    "number": 1,
                },
            )
        options = TuningOptions(
            max_amplitude_vpp=min(rig.fgen.limits.max_amplitude_vpp, output.amplitude_limit_vpp),
            probe_vpp=args.probe_vpp,
            record_s=args.record_s,
            settle_s=args.settle_s,
            max_iterations=args.max_iterations,
            leave_on=args.leave_on,
        )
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
                f"max_amplitude_vpp = {options.max_amplitude_vpp!r}",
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
            write_snapshot(writer, {"fgen": output, "daq": recorder.daq})
            result = tune_forcing(
                output,
                recorder,
                drive_groups(rig.speakers),
                target,
                clock,
                options,
                TuningRunLog(writer),
                feed,
            )
    setting_path = args.setting or args.run_file.with_name(args.run_file.stem + "_setting.toml")
    save_setting(setting_path, ForcingSetting.from_result(result, "hot" if args.hot else "cold"))
    report = result.to_json() | {
        "run_file": str(args.run_file),
        "setting_file": str(setting_path),
        "max_amplitude_vpp": options.max_amplitude_vpp,
    }
    if args.plot is not None:
        label = f"target SR {target.spin_ratio:+.2f}, {target.amplitude_pa:g} Pa"
        report["plot"] = str(plot_tuning({label: result}, args.plot))
    print_json(report)
    return 0 if result.converged else 1
