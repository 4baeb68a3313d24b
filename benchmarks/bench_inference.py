"""Inference: latency of one shape at batch 1 and throughput batched, the quickstart and the paper-size model.

Two models: ``quickstart``, the shipped trained checkpoint (``spaformer.engine.weights``, 256 points
per part, what ``spaformer assemble quickstart`` runs), and ``paper-d256``, the published code's size
(d_model 256, PointNet 64-64-64-128-1024, 1000 points per part; random weights, which cost the same).
Both through the predictor that evaluation uses (eval mode, no gradient; the batch moved to the
device and the poses back). Inputs: random parts, part counts drawn from the synthetic quickstart
distribution.

- latency: ``--latency-shapes`` shapes one at a time (batch 1), the median over the shapes;
- throughput: shapes per second at each ``--batch`` size, the median over ``--repeats`` batches;

each at every ``--threads`` count (torch intra-op threads; default 1 and 2: on a shared machine
two threads can be many times slower than one, see docs/performance.md).

Prints a table and writes JSON (machine, versions, threads, load, CPU time) to
``benchmarks/results/inference.json``.

    python benchmarks/bench_inference.py
    python benchmarks/bench_inference.py --threads 1
    python benchmarks/bench_inference.py --quick
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchlib import RunRecord, default_out, make_model, part_counts, print_table, random_batch, set_threads, sync

from spaformer.engine.checkpoint import read_checkpoint_meta
from spaformer.engine.inference import checkpoint_predictor
from spaformer.engine.trainer import make_predictor
from spaformer.engine.weights import shipped_checkpoint

MODELS = ("quickstart", "paper-d256")
PAPER_POINTS = 1000


def load_predictor(name: str, device: str | torch.device = "cpu") -> tuple[Callable, int]:
    """The predictor of a benchmarked model and its points per part."""
    if name == "quickstart":
        ck = shipped_checkpoint("quickstart")
        predict, _ = checkpoint_predictor(ck, device=str(device))
        return predict, int(read_checkpoint_meta(ck)[1]["data"]["points_per_part"])
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; choose from {', '.join(MODELS)}")
    model = make_model(name, seed=0).to(device)
    return make_predictor(model, torch.device(device)), PAPER_POINTS


def inference_timings(predict: Callable, n_points: int, pool: np.ndarray, latency_shapes: int,
                      batch_sizes: list[int], repeats: int, device: str | torch.device = "cpu",
                      seed: int = 0, points: int | None = None) -> dict[str, Any]:
    """Latency (batch 1, median over shapes) and throughput (shapes/s per batch size) of ``predict``.

    points: overrides ``n_points`` (a smoke run's smaller clouds). Inputs are made on the CPU
    (not timed); the timed call includes moving the batch to ``device`` and the poses back.
    """
    n = points or n_points
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    predict(random_batch([int(pool.max())], n, gen))  # warm-up (first-call allocations)
    lat = []
    for c in rng.choice(pool, latency_shapes):
        batch = random_batch([int(c)], n, gen)
        sync(device)
        t0 = time.perf_counter()
        predict(batch)
        sync(device)
        lat.append(time.perf_counter() - t0)
    out: dict[str, Any] = {"points_per_part": n, "latency_batch1_median_s": statistics.median(lat),
                           "latency_batch1_p90_s": float(np.quantile(lat, 0.9)), "latency_shapes": latency_shapes,
                           "throughput": []}
    for b in batch_sizes:
        batches = [random_batch(rng.choice(pool, b).tolist(), n, gen) for _ in range(repeats + 1)]
        predict(batches[0])
        walls, cpus = [], []
        for batch in batches[1:]:
            sync(device)
            c0, t0 = time.process_time(), time.perf_counter()
            predict(batch)
            sync(device)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        med = statistics.median(walls)
        out["throughput"].append({"batch": b, "median_s": med, "cpu_median_s": statistics.median(cpus),
                                  "shapes_per_s": b / med, "repeats": repeats})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    parser.add_argument("--latency-shapes", type=int, default=20)
    parser.add_argument("--batch", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to run at")
    parser.add_argument("--data", default=None, help="dataset whose part counts are used "
                        "(default: the synthetic quickstart distribution)")
    parser.add_argument("--quick", action="store_true", help="smoke run: quickstart model, tiny sizes")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    points = None
    if args.quick:
        args.models, args.latency_shapes, args.batch, args.repeats, points = ["quickstart"], 3, [4], 1, 32
        args.threads = [torch.get_num_threads()]
    record = RunRecord("SPAFormer inference (predictor: eval mode, no gradient), CPU, float32",
                       "bench_inference.py", argv)
    pool = part_counts(args.data)
    rows = []
    for threads in args.threads:
        set_threads(threads)
        for name in args.models:
            predict, n = load_predictor(name)
            r = inference_timings(predict, n, pool, args.latency_shapes, args.batch, args.repeats, points=points)
            rows.append({"model": name, "threads": threads, **r})
    print(record.header())
    print(f"part counts: {args.data or 'synthetic quickstart distribution'} (mean {pool.mean():.2f})")
    table = []
    for r in rows:
        table.append([r["model"], r["points_per_part"], r["threads"], 1,
                      f"{1000 * r['latency_batch1_median_s']:.1f} ms", 1 / r["latency_batch1_median_s"]])
        table += [[r["model"], r["points_per_part"], r["threads"], t["batch"], f"{1000 * t['median_s']:.1f} ms",
                   t["shapes_per_s"]] for t in r["throughput"]]
    print_table(["model", "points", "threads", "batch", "time per batch", "shapes/s"], table)
    record["part_counts"] = args.data or "synthetic quickstart distribution"
    record["mean_parts_per_shape"] = float(pool.mean())
    record["results"] = rows
    record.write(args.out or default_out("inference", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
