"""``agrigraph sim ugv``: write a simulated localization dataset (MCAP) of the ground robot."""

from __future__ import annotations

import argparse

from agrigraph.cli import Commands, print_json


def add_ugv_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sim ugv``."""
    parser.add_argument("--pattern", choices=["A", "B"], default="A",
                        help="A: six rows, constant heading (half backwards); B: always forward, headland turns")
    parser.add_argument("--gps", choices=["rtk", "ppp"], default="rtk", help="GNSS receiver model")
    parser.add_argument("--outage", action="store_true",
                        help="RTK degrades to PPP-like errors for 1.5 rows (thesis Dataset C)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S simulated seconds (default: when the pattern is done)")
    parser.add_argument("--camera", action="store_true", help="render RGB+NIR images at 1 Hz (slow)")
    parser.add_argument("--lidar", action=argparse.BooleanOptionalAction, default=True,
                        help="16-beam LiDAR scans at 1 Hz")
    parser.add_argument("--seed", type=int, default=0, help="seed of the field and of every sensor")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="recording to write")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON line")


def run_ugv(args: argparse.Namespace) -> int:
    """Run the simulation into the recording; returns the exit code."""
    from nodes.sim.ugv_sim import UgvSimConfig, write_recording
    config = UgvSimConfig(pattern=args.pattern, gps=args.gps, outage=args.outage, duration_s=args.duration,
                          camera=args.camera, lidar=args.lidar, seed=args.seed)
    summary = write_recording(config, args.output)
    summary["realtime_factor"] = summary["sim_s"] / summary["wall_s"] if summary["wall_s"] > 0 else None
    if args.json:
        print_json(summary)
    else:
        print(f"wrote {summary['messages']} messages, {summary['sim_s']:.1f} s simulated in "
              f"{summary['wall_s']:.1f} s to {summary['path']}")
    return 0


def add_stats_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sim ugv-stats``."""
    parser.add_argument("recording", metavar="FILE.mcap", help="a recording with GNSS and ground truth")
    parser.add_argument("--json", action="store_true", help="print the statistics as one JSON line")


def run_stats(args: argparse.Namespace) -> int:
    """Print the raw GNSS error statistics of a recording."""
    from nodes.sim.ugv_sim import gps_error_stats
    stats = gps_error_stats(args.recording)
    if args.json:
        print_json(stats)
    else:
        print(f"{stats['fixes']} fixes over {stats['duration_s']:.0f} s: RMSE {stats['rmse_gps_m']:.3f} m "
              f"(horizontal {stats['rmse_gps_h_m']:.3f} m, vertical {stats['rmse_gps_v_m']:.3f} m), "
              f"status share {stats['status_share']}")
    return 0


def add_noise_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sim ugv-noise``."""
    parser.add_argument("--hours", type=float, default=3.0, help="simulated hours per sensor")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the statistics as one JSON line")


def run_noise(args: argparse.Namespace) -> int:
    """Print the measured long-run noise statistics of the default sensor models."""
    from nodes.sim.sensors import noise_statistics
    stats = noise_statistics(args.hours, args.seed)
    if args.json:
        print_json(stats)
    else:
        for key, value in stats.items():
            print(f"{key:24s} {value:.4f}")
    return 0


def register(commands: Commands) -> None:
    """Add ``sim ugv``, ``sim ugv-stats`` and ``sim ugv-noise``."""
    commands.add("sim ugv", run_ugv, configure=add_ugv_args,
                 help="simulate the ground robot over the field and record a localization dataset")
    commands.add("sim ugv-stats", run_stats, configure=add_stats_args,
                 help="raw GNSS error of a recording against its ground truth")
    commands.add("sim ugv-noise", run_noise, configure=add_noise_args,
                 help="long-run RMSE of the default GNSS (RTK, PPP) and IMU models")
