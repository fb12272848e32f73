"""Commands of the field world's look: ``data synth``, ``bench render`` and ``eval render``."""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from PIL import Image

from agrigraph.cli import Commands, print_json, progress
from nodes.sim.synth import CHANNELS, WEED_MIX, ImageStatistics, SynthConfig, render_sample, sample_files, write_index


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 1296x966, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"size must be at least 16x16, got {text!r}")
    return w, h


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _config(args: argparse.Namespace) -> SynthConfig:
    w, h = args.size
    return SynthConfig(crop=args.crop, channels=args.channels, width=w, height=h)


def _sample_job(job: tuple[SynthConfig, int, int]) -> dict[str, bytes]:
    return sample_files(*job)


def add_synth_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=_positive, required=True, help="number of images")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (same seed => identical files)")
    p.add_argument("--crop", choices=sorted(WEED_MIX), default="carrot")
    p.add_argument("--channels", choices=CHANNELS, default="rgbnir",
                   help="files per sample: rgb (_rgb), rgbnir (+ _nir), rnir (+ CWFID-style _rnir false colour)")
    p.add_argument("--size", type=_size, default=(1296, 966), help="WxH (same field of view as 1296x966)")
    p.add_argument("--workers", type=int, choices=(1, 2), default=2, help="worker processes (at most 2)")


def run_synth(args: argparse.Namespace) -> int:
    """Write ``--n`` samples and ``index.json`` into ``--out``."""
    config = _config(args)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(config, args.seed, i) for i in range(args.n)]
    start, cpu_start = time.perf_counter(), _cpu_seconds()
    if args.workers > 1 and args.n > 1:
        with get_context("fork").Pool(args.workers) as pool:
            for files in progress(pool.imap(_sample_job, jobs), total=args.n, desc="synth"):
                _write(out, files)
    else:
        for job in progress(jobs, total=args.n, desc="synth"):
            _write(out, _sample_job(job))
    write_index(out, config, args.seed, args.n)
    elapsed, cpu = time.perf_counter() - start, _cpu_seconds() - cpu_start
    print(f"wrote {args.n} samples to {out} in {elapsed:.1f} s ({args.n / elapsed:.2f} images/s; "
          f"{1000 * cpu / args.n:.0f} ms CPU per image over all processes, load {os.getloadavg()[0]:.1f})")
    return 0


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (the pool workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _write(out: Path, files: dict[str, bytes]) -> None:
    for name, data in files.items():
        (out / name).write_bytes(data)


def add_bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=_positive, default=10, help="images to render (distinct scenes)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run_bench(args: argparse.Namespace) -> int:
    """Render ``--n`` CWFID-like 1296x966 RGB+NIR frames (new scenes, then the same frames of the now
    known field); median wall and CPU time per frame."""
    config = SynthConfig()
    render_sample(config, args.seed, 10_000)  # warm-up (imports, caches)
    wall, cpu, veg = [], [], []
    for i in progress(range(args.n), total=args.n, desc="render"):
        t0, c0 = time.perf_counter(), time.process_time()
        img = render_sample(config, args.seed, i)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        veg.append(float((img.labels > 0).mean()))
    # the same frames again: a simulator re-rendering a known field has its plant geometry cached
    known_wall, known_cpu = [], []
    for i in range(args.n):
        t0, c0 = time.perf_counter(), time.process_time()
        render_sample(config, args.seed, i)
        known_wall.append(time.perf_counter() - t0)
        known_cpu.append(time.process_time() - c0)
    result = {"images": args.n, "width": config.width, "height": config.height,
              "ms_per_image_p50": round(1000 * float(np.median(wall)), 1),
              "cpu_ms_per_image_p50": round(1000 * float(np.median(cpu)), 1),
              "known_field_ms_per_image_p50": round(1000 * float(np.median(known_wall)), 1),
              "known_field_cpu_ms_per_image_p50": round(1000 * float(np.median(known_cpu)), 1),
              "vegetation_share_p50": round(float(np.median(veg)), 4),
              "load_avg_1m": round(os.getloadavg()[0], 2), "cores": os.cpu_count()}
    if args.json:
        print_json(result)
    else:
        print("\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


def add_eval_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", type=Path, default=None,
                   help="CWFID folder (default $AGRIGRAPH_DATA/cwfid or ../shared/data/cwfid)")
    p.add_argument("--n", type=_positive, default=40, help="synthetic images to compare")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def cwfid_dir() -> Path:
    """The CWFID folder of the shared data ($AGRIGRAPH_DATA overrides ../shared/data)."""
    env = os.environ.get("AGRIGRAPH_DATA")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    return root / "cwfid"


def cwfid_statistics(root: Path) -> dict:
    """Pooled R/NIR/NDVI statistics of the CWFID images with their crop/weed annotations."""
    images = sorted((root / "images").glob("*_image.png"))
    if not images:
        raise FileNotFoundError(f"no CWFID images under {root / 'images'}")
    stats = ImageStatistics()
    for path in progress(images, total=len(images), desc="cwfid"):
        raw = np.asarray(Image.open(path))
        ann = np.asarray(Image.open(root / "annotations" / path.name.replace("_image", "_annotation")).convert("RGB"))
        labels = np.zeros(raw.shape[:2], np.uint8)
        labels[(ann[..., 1] > 127) & (ann[..., 0] <= 127)] = 1
        labels[(ann[..., 0] > 127) & (ann[..., 1] <= 127)] = 2
        stats.add(raw[..., 0], raw[..., 1], labels)
    return stats.summary()


def run_eval(args: argparse.Namespace) -> int:
    """Compare synthetic carrot images with CWFID: per-class R, NIR, NDVI and plant component sizes."""
    root = args.data or cwfid_dir()
    if not (root / "images").is_dir():
        print(f"error: CWFID folder {root} not found (pass --data or set AGRIGRAPH_DATA)", file=sys.stderr)
        return 2
    real = cwfid_statistics(root)
    synth = ImageStatistics()
    config = SynthConfig(crop="carrot", channels="rnir")
    for i in progress(range(args.n), total=args.n, desc="synth"):
        img = render_sample(config, args.seed, i)
        synth.add(img.rgb[..., 0], img.nir, img.labels)
    result = {"real": real, "synthetic": synth.summary()}
    if args.json:
        print_json(result)
    else:
        for key in ("soil", "crop", "weed", "vegetation", "crop_component_px", "weed_component_px"):
            print(f"{key}:\n  real      {real.get(key)}\n  synthetic {result['synthetic'].get(key)}")
    return 0


def register(commands: Commands) -> None:
    """Add ``data synth``, ``bench render`` and ``eval render``."""
    commands.add("data synth", run_synth, configure=add_synth_args,
                 help="write a synthetic RGB+NIR crop/weed dataset with pixel labels")
    commands.add("bench render", run_bench, configure=add_bench_args,
                 help="rendering speed of one 1296x966 RGB+NIR camera frame")
    commands.add("eval render", run_eval, configure=add_eval_args,
                 help="compare synthetic image statistics with real CWFID images")
