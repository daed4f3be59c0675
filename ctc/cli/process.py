"""``ctc process CAMPAIGN_DIR``: phase-averaged, reconstructed volumes of a forced campaign."""

from __future__ import annotations

import argparse
import sys

from ctc.cli.arguments import (
    bounded,
    existing_dir,
    existing_file,
    non_negative_int,
    output_dir,
    scheduler_address,
)
from ctc.cli.common import print_json
from foundation.errors import ConfigError
from reconstruction.algorithms.registry import METHOD_NAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "process",
        help="phase-average, calibrate and reconstruct a forced campaign (mean + phase volumes, figures)",
        description="Process a campaign directory: frame phases from the reference pressure, streaming "
        "phase averages of every view, calibration per view, reconstruction of the mean and every phase "
        "volume, one results HDF5 file and figures. Tasks run on a loopback Dask LocalCluster, or on "
        "--scheduler. Finished pieces are cached in OUT/cache and not redone. Prints a JSON summary.",
    )
    parser.add_argument(
        "campaign", type=existing_dir, nargs="?", metavar="CAMPAIGN_DIR", help="the campaign directory"
    )
    parser.add_argument(
        "--config", type=existing_file, metavar="PROCESS.toml", help="processing config (default: built-in)"
    )
    parser.add_argument(
        "--phases", type=bounded(int, 1, 360), default=None, help="phase bins (overrides phase.bins)"
    )
    parser.add_argument("--method", choices=METHOD_NAMES, default=None,
                        help="reconstruction method (overrides reconstruction.method)")  # fmt: skip
    parser.add_argument(
        "--out", type=output_dir, default=None, help="output directory (default CAMPAIGN_DIR/processed)"
    )
    parser.add_argument("--scheduler", type=scheduler_address, default=None, metavar="ADDRESS",
                        help="a dask.distributed scheduler (tls://host:port; plain tcp only on loopback)")  # fmt: skip
    parser.add_argument(
        "--tls-ca", type=existing_file, default=None, help="CA certificate for a TLS scheduler"
    )
    parser.add_argument(
        "--tls-cert", type=existing_file, default=None, help="client certificate for a TLS scheduler"
    )
    parser.add_argument("--tls-key", type=existing_file, default=None, help="client key for a TLS scheduler")
    parser.add_argument("--workers", type=non_negative_int, default=0,
                        help="local cluster: 0 = one in-process worker (default), N = N worker processes")  # fmt: skip
    parser.add_argument("--serial", action="store_true", help="no Dask: run every task in this process")
    parser.add_argument("--make-synthetic", type=output_dir, default=None, metavar="DIR",
                        help="write a small synthetic forced campaign (with DIR/process.toml) and exit")  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.make_synthetic is not None:
        from sim.synthetic_campaign import SyntheticCampaign

        campaign = SyntheticCampaign()
        layout = campaign.write(args.make_synthetic)
        print_json({"campaign": str(layout.root), "views_deg": list(campaign.views_deg),
                    "config": str(layout.root / "process.toml")})  # fmt: skip
        return 0
    from reconstruction.pipeline import TlsFiles, dask_client, load_process_config, process_campaign

    if args.campaign is None:
        raise ConfigError("ctc process: give CAMPAIGN_DIR (or --make-synthetic DIR)")
    config = load_process_config(args.config)
    if args.phases is not None:
        config.phase.bins = args.phases
    if args.method is not None:
        config.reconstruction.method = args.method
    tls_given = [args.tls_ca, args.tls_cert, args.tls_key]
    if any(tls_given) and not all(tls_given):
        raise ConfigError("--tls-ca, --tls-cert and --tls-key go together")
    tls = TlsFiles(args.tls_ca, args.tls_cert, args.tls_key) if all(tls_given) else None
    out = args.out or args.campaign / "processed"

    def disk(needed: int, free: int) -> None:
        print(f"ctc process: needs about {needed / 1e6:.0f} MB of disk in {out} (results and cache); "
              f"{free / 1e6:.0f} MB free", file=sys.stderr)  # fmt: skip

    if args.serial:
        result = process_campaign(args.campaign, out, config, on_disk_estimate=disk)
    else:
        with dask_client(args.scheduler, tls, args.workers) as client:
            result = process_campaign(args.campaign, out, config, client=client, on_disk_estimate=disk)
    print_json(result.summary())
    return 0
