"""A measured ceiling: the machine's float32 matmul rate, the model's counted FLOPs, the fraction a step reaches.

1. Matrix multiply through torch (``torch.mm``, float32): GFLOP/s = 2 n^3 / time for square sizes,
   at 1 and 2 threads, plus one PointNet-shaped product (many rows, narrow: (32768, 128) x (128, 1024),
   the published PointNet's widest layer).
2. FLOPs per sample COUNTED by ``torch.utils.flop_counter.FlopCounterMode`` (it counts matmul,
   linear, bmm, convolution and attention ops; element-wise ops, norms, max-pools, the KD-tree
   search and the optimizer are not counted) on a batch of ``--batch`` shapes whose part counts
   average the synthetic quickstart mean: the forward pass, and forward + loss + backward.
3. The fraction of the ceiling a training step reaches: counted FLOPs of a step / measured step time
   (forward + matching + loss + backward + Adam on batches with those part counts), over the best
   square-matmul rate (over the thread counts measured: on a shared machine 1 thread can beat 2).

Prints tables and writes JSON (machine, versions, threads, load, CPU time) to
``benchmarks/results/ceiling.json``.

    python benchmarks/bench_ceiling.py
    python benchmarks/bench_ceiling.py --quick
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import torch
from bench_train_step import MATCH_POINTS, Variant, train_steps
from benchlib import (
    RunRecord,
    counts_at_mean,
    default_out,
    make_model,
    measure,
    part_counts,
    print_table,
    random_batch,
    set_threads,
)
from torch.utils.flop_counter import FlopCounterMode

from spaformer.scoring.losses import assembly_loss

POINTS = {"quickstart": 256, "paper-d256": 1000, "paper-d512": 1000}


def matmul_rate(m: int, k: int, n: int, threads: int, repeats: int) -> dict[str, Any]:
    """GFLOP/s of ``(m, k) @ (k, n)`` float32 at ``threads`` torch threads (2 m k n per product)."""
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        g = torch.Generator().manual_seed(0)
        a, b = torch.randn(m, k, generator=g), torch.randn(k, n, generator=g)
        out = torch.empty(m, n)
        t = measure(lambda: torch.mm(a, b, out=out), repeats, warmup=1)
    finally:
        torch.set_num_threads(old)
    return {"shape": f"{m}x{k} @ {k}x{n}", "square": m == k == n, "threads": threads, "median_s": t.median_s,
            "gflops": 2 * m * k * n / t.median_s / 1e9}


def counted_flops(size: str, counts: list[int], n_points: int) -> dict[str, int]:
    """FLOPs counted by FlopCounterMode for one batch with ``counts`` parts per shape: forward, and
    forward + loss + backward (train mode, as in a training step)."""
    model = make_model(size, seed=0)
    batch = random_batch(counts, n_points, torch.Generator().manual_seed(0))
    with FlopCounterMode(display=False) as fwd:
        model(batch)
    with FlopCounterMode(display=False) as full:
        loss = assembly_loss(model(batch), batch, match_points=MATCH_POINTS)["total"]
        loss.backward()
    return {"forward": fwd.get_total_flops(), "forward_backward": full.get_total_flops()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["quickstart", "paper-d256", "paper-d512"],
                        choices=list(POINTS))
    parser.add_argument("--matmul", type=int, nargs="+", default=[256, 512, 1024, 2048], help="square sizes")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="matmul thread counts")
    parser.add_argument("--batch", type=int, default=16, help="shapes per counted / timed batch")
    parser.add_argument("--repeats", type=int, default=5, help="matmul repeats")
    parser.add_argument("--step-repeats", type=int, default=2, help="timed training steps per size")
    parser.add_argument("--points", type=int, default=None, help="points per part (default: per size)")
    parser.add_argument("--data", default=None, help="dataset whose mean part count is used "
                        "(default: the synthetic quickstart distribution)")
    parser.add_argument("--quick", action="store_true", help="smoke run: tiny sizes")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    wide = (32768, 128, 1024)
    if args.quick:
        args.sizes, args.matmul, args.threads, args.batch, args.repeats, args.step_repeats = (
            ["quickstart"], [128], [1], 2, 1, 1)
        args.points, wide = 32, (1024, 64, 128)
    step_threads = set_threads(None)
    record = RunRecord("ceiling: float32 matmul rate, counted model FLOPs, fraction reached by a training step",
                       "bench_ceiling.py", argv)
    mean = float(part_counts(args.data).mean())
    counts = counts_at_mean(mean, args.batch)

    matmul = [matmul_rate(n, n, n, th, args.repeats) for th in args.threads for n in args.matmul]
    matmul += [matmul_rate(*wide, th, args.repeats) for th in args.threads]
    best = {th: max(r["gflops"] for r in matmul if r["threads"] == th and r["square"]) for th in args.threads}
    ceiling_threads = max(best, key=best.get)  # the machine's best rate, at whichever thread count gave it
    ceiling = best[ceiling_threads]

    models = []
    for size in args.sizes:
        n = args.points or POINTS[size]
        f = counted_flops(size, counts, n)
        step = train_steps(size, args.batch, n, None, Variant(), args.step_repeats, counts=counts)
        achieved = f["forward_backward"] / step["median_s"] / 1e9
        models.append({"size": size, "points_per_part": n, "batch": args.batch,
                       "mean_parts": sum(counts) / len(counts),
                       "flops_forward_per_sample": f["forward"] / args.batch,
                       "flops_forward_backward_per_sample": f["forward_backward"] / args.batch,
                       "step_s": step["median_s"], "step_cpu_s": step["cpu_median_s"],
                       "achieved_gflops": achieved, "ceiling_gflops": ceiling,
                       "fraction_of_ceiling": achieved / ceiling})

    print(record.header())
    print("float32 matmul through torch (torch.mm), median of", args.repeats)
    print_table(["shape", "threads", "time (ms)", "GFLOP/s"],
                [[r["shape"], r["threads"], 1000 * r["median_s"], r["gflops"]] for r in matmul])
    print(f"\nmodel FLOPs (FlopCounterMode) per sample at {sum(counts) / len(counts):.3f} parts; training step "
          f"at batch {args.batch}, {step_threads} threads; ceiling = the best square matmul "
          f"({ceiling:.0f} GFLOP/s, {ceiling_threads} thread(s))")
    print_table(["size", "points", "fwd GFLOP", "fwd+bwd GFLOP", "step (s)", "achieved GFLOP/s", "of ceiling"],
                [[m["size"], m["points_per_part"], m["flops_forward_per_sample"] / 1e9,
                  m["flops_forward_backward_per_sample"] / 1e9, m["step_s"], m["achieved_gflops"],
                  f"{100 * m['fraction_of_ceiling']:.1f} %"] for m in models])
    record["step_threads"] = step_threads
    record["mean_parts_per_shape"] = mean
    record["batch_part_counts"] = counts
    record["matmul"] = matmul
    record["best_square_gflops"] = {str(k): v for k, v in best.items()}
    record["ceiling_gflops"], record["ceiling_threads"] = ceiling, ceiling_threads
    record["models"] = models
    record.write(args.out or default_out("ceiling", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
