"""Dataset build rates: the synthetic builder and the PartNet importer, in shapes per second.

- synthetic: ``build_synthetic_dataset`` of ``--shapes`` shapes of the quickstart preset (256 points
  per part, all 21 categories in the paper's proportions), written to a temporary directory, at each
  ``--workers`` count; the whole build (generation, sampling, records, writing) is timed.
- PartNet: ``import_partnet`` of the raw PartNet samples in ``<repo>/../shared/data/partnet_samples``
  (research-only data, read in place; a note and no numbers when absent), 1000 points per part,
  ``max_parts`` 40 (they have 32 and 27 parts), one worker, a fresh output each repeat.

Prints a table and writes JSON (machine, versions, threads, load, CPU time) to
``benchmarks/results/build.json``.

    python benchmarks/bench_build.py
    python benchmarks/bench_build.py --shapes 500 --workers 1 2
    python benchmarks/bench_build.py --quick
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchlib import RunRecord, default_out, print_table

from spaformer.data.importers.common import BuildSettings
from spaformer.data.importers.partnet import PartNetConfig, import_partnet
from spaformer.data.store import open_dataset
from spaformer.data.synthetic import build_synthetic_dataset, configure

REPO = Path(__file__).resolve().parents[1]
PARTNET_SAMPLES = REPO.parent / "shared" / "data" / "partnet_samples"


def synthetic_rate(preset: str, shapes: int, points: int | None, workers: int, root: Path) -> dict[str, Any]:
    """Build ``shapes`` shapes of ``preset`` with ``workers`` processes; shapes/s of the whole build."""
    config = configure(preset, shapes=shapes, points=points)
    out = root / f"synth-{workers}"
    c0, t0 = time.process_time(), time.perf_counter()
    build_synthetic_dataset(config, out, workers=workers, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    store = open_dataset(out)
    return {"source": "synthetic", "preset": preset, "workers": workers, "shapes": len(store),
            "parts": int(store.part_counts.sum()), "points_per_part": config.points_per_part,
            "wall_s": wall, "main_process_cpu_s": cpu, "shapes_per_s": len(store) / wall}


def partnet_rate(samples: Path, points: int, repeats: int, root: Path) -> dict[str, Any]:
    """Import the raw PartNet samples ``repeats`` times (one worker); the median shapes/s."""
    config = PartNetConfig(root=samples, stats=samples / "stats", n_points=points, max_parts=40,
                           keep_unsplit=True)
    walls, kept, parts = [], 0, 0
    for k in range(repeats):
        out = root / f"partnet-{k}"
        t0 = time.perf_counter()
        result = import_partnet(config, BuildSettings(out_dir=out, workers=1, progress=False))
        walls.append(time.perf_counter() - t0)
        kept, parts = len(result.kept), int(open_dataset(out).part_counts.sum())
    wall = statistics.median(walls)
    return {"source": "partnet", "workers": 1, "shapes": kept, "parts": parts, "points_per_part": points,
            "wall_s": wall, "times_s": walls, "shapes_per_s": kept / wall, "parts_per_s": parts / wall}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", type=int, default=200, help="synthetic shapes per build")
    parser.add_argument("--preset", default="quickstart")
    parser.add_argument("--synth-points", type=int, default=None, help="points per part (default: the preset's)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--partnet", type=Path, default=PARTNET_SAMPLES, help="raw PartNet samples")
    parser.add_argument("--partnet-points", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2, help="PartNet imports")
    parser.add_argument("--quick", action="store_true", help="smoke run: 21 tiny shapes, 16 points")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.quick:
        args.shapes, args.preset, args.synth_points, args.workers = 21, "tiny", 16, [1]
        args.partnet_points, args.repeats = 64, 1
    record = RunRecord("dataset build rates (synthetic builder, PartNet importer), CPU", "bench_build.py", argv)
    rows, notes = [], []
    with tempfile.TemporaryDirectory(prefix="spaformer-bench-build-") as tmp:
        for w in args.workers:
            rows.append(synthetic_rate(args.preset, args.shapes, args.synth_points, w, Path(tmp)))
        if args.partnet.is_dir():
            rows.append(partnet_rate(args.partnet, args.partnet_points, args.repeats, Path(tmp)))
        else:
            notes.append(f"PartNet import skipped: {args.partnet} is absent")
    print(record.header())
    print_table(["source", "workers", "shapes", "parts", "points", "wall (s)", "shapes/s"],
                [[r["source"], r["workers"], r["shapes"], r["parts"], r["points_per_part"], r["wall_s"],
                  r["shapes_per_s"]] for r in rows])
    for n in notes:
        print(n)
    record["results"] = rows
    record["notes"] = notes
    record.write(args.out or default_out("build", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
