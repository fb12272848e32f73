"""``agrigraph eval localization`` and ``agrigraph import bonirob``."""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from agrigraph.cli import Commands, print_json
from nodes.fusion.params import ALL_CUES, FusionParams


def _eval_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recording", required=True, type=Path, help="rosbag2-style MCAP with the UGV topics")
    parser.add_argument("--cues", default=",".join(ALL_CUES), help=f"comma-separated subset of {','.join(ALL_CUES)}")
    parser.add_argument("--mode", choices=("batch", "sliding", "causal"), default="batch",
                        help="batch LM over the whole run; the sliding window's output (each node as it leaves "
                             "the window); causal: the bound for any causal estimator, each node from a batch "
                             "over the data received until it leaves the window")
    parser.add_argument("--baseline", choices=("ekf",), default=None, help="evaluate the EKF baseline instead")
    parser.add_argument("--window-s", type=float, default=None, help="sliding-window lag [s]")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override one FusionParams field (repeatable), e.g. gps_tau_standalone_s=0")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def param_overrides(items: list[str]) -> dict[str, object]:
    """``NAME=VALUE`` strings -> FusionParams keyword arguments, typed like the field's default."""
    defaults = {f.name: f.default for f in fields(FusionParams)}
    out: dict[str, object] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in defaults or name == "cues":
            raise SystemExit(f"eval localization: --param wants NAME=VALUE with NAME a FusionParams field "
                             f"(not cues), got {item!r}")
        kind = type(defaults[name])
        try:
            out[name] = kind(text)
        except ValueError:
            raise SystemExit(f"eval localization: --param {name} needs a {kind.__name__}, got {text!r}") from None
    return out


def run_eval(args: argparse.Namespace) -> int:
    """Evaluate the localization of one recording against its ground truth."""
    from nodes.fusion.evaluate import evaluate

    if not args.recording.is_file():
        raise SystemExit(f"eval localization: no such recording {args.recording}")
    extra = {} if args.window_s is None else {"window_s": args.window_s}
    extra.update(param_overrides(args.param))
    result = evaluate(args.recording, FusionParams(cues=args.cues, **extra), args.mode, args.baseline)
    if extra:
        result["params"] = extra
    if args.json:
        print_json(result)
    else:
        for key, value in result.items():
            print(f"{key:>14}: {value}")
    return 0


def _import_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, help="Sugar Beets 2016 folder (bonirob_* session + calibration/)")
    parser.add_argument("-o", "--output", required=True, type=Path, help="output .mcap")
    parser.add_argument("--no-camera", action="store_true", help="leave the JAI images out")
    parser.add_argument("--json", action="store_true")


def run_import(args: argparse.Namespace) -> int:
    """Convert the BoniRob recording layout into the topic contract."""
    from nodes.fusion.bonirob import import_bonirob

    counts = import_bonirob(args.dir, args.output, camera=not args.no_camera)
    if args.json:
        print_json({"output": str(args.output), "messages": counts})
    else:
        for topic, n in counts.items():
            print(f"{n:6d}  {topic}")
    return 0


def register(commands: Commands) -> None:
    """Add the fusion room's commands."""
    commands.add("eval localization", run_eval, configure=_eval_args,
                 help="multi-cue pose-graph localization (or the EKF baseline) vs ground truth")
    commands.add("import bonirob", run_import, configure=_import_args,
                 help="convert a Sugar Beets 2016 (BoniRob) recording into a contract MCAP")
