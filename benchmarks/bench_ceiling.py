"""A measured ceiling: the machine's matmul rate, the model's counted FLOPs, the fraction a step reaches.

1. Matrix multiply through torch (``torch.mm``, float32, and bfloat16 too where the timed step runs
   under bf16 autocast): GFLOP/s = 2 n^3 / time for square sizes, at 1 and 2 threads, plus one
   PointNet-shaped product (many rows, narrow: (32768, 128) x (128, 1024), the published
   PointNet's widest layer).
2. FLOPs per sample COUNTED by ``torch.utils.flop_counter.FlopCounterMode`` (it counts matmul,
   linear, bmm, convolution and attention ops; element-wise ops, norms, max-pools, the KD-tree
   search and the optimizer are not counted) on a batch of ``--batch`` shapes whose part counts
   average the synthetic quickstart mean: the forward pass, and forward + loss + backward.
3. The fraction of the ceiling a training step reaches: counted FLOPs of a step / measured step time
   (forward + matching + loss + backward + Adam on batches with those part counts, run as
   ``--variant`` of ``bench_train_step.py`` does: by default ``default``, what ``spaformer train``
   does in a long run), over the best float32 square-matmul rate (over the thread counts measured:
   on a shared machine 1 thread can beat 2); for a bf16 step also over the best bf16 rate.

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
from bench_train_step import MATCH_POINTS, VARIANTS, train_steps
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


def matmul_rate(m: int, k: int, n: int, threads: int, repeats: int,
                dtype: torch.dtype = torch.float32) -> dict[str, Any]:
    """GFLOP/s of ``(m, k) @ (k, n)`` in ``dtype`` at ``threads`` torch threads (2 m k n per product)."""
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        g = torch.Generator().manual_seed(0)
        a, b = torch.randn(m, k, generator=g).to(dtype), torch.randn(k, n, generator=g).to(dtype)
        out = torch.empty(m, n, dtype=dtype)
        t = measure(lambda: torch.mm(a, b, out=out), repeats, warmup=1)
    finally:
        torch.set_num_threads(old)
    return {"shape": f"{m}x{k} @ {k}x{n}", "square": m == k == n, "threads": threads,
            "dtype": str(dtype).removeprefix("torch."), "median_s": t.median_s,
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
    parser.add_argument("--variant", default="default", choices=list(VARIANTS),
                        help="how the timed step runs (bench_train_step.py's variants; default: default)")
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
    record = RunRecord("ceiling: matmul rate, counted model FLOPs, fraction reached by a training step",
                       "bench_ceiling.py", argv)
    mean = float(part_counts(args.data).mean())
    counts = counts_at_mean(mean, args.batch)

    models, steps = [], {}
    for size in args.sizes:  # the steps first: whether the variant runs in bf16 decides the ceilings
        n = args.points or POINTS[size]
        # A smoke run resolves the default for a short run (nothing compiles); a real one for a long run.
        steps[size] = train_steps(size, args.batch, n, None, VARIANTS[args.variant], args.step_repeats,
                                  counts=counts, run_updates=1 if args.quick else 10_000)
    dtypes = [torch.float32] + ([torch.bfloat16] if any(s["bf16"] for s in steps.values()) else [])
    matmul = [matmul_rate(n, n, n, th, args.repeats, dt) for dt in dtypes for th in args.threads for n in args.matmul]
    matmul += [matmul_rate(*wide, th, args.repeats, dt) for dt in dtypes for th in args.threads]
    best: dict[tuple[str, int], float] = {}  # (dtype, threads) -> the best square-matmul rate
    for r in matmul:
        if r["square"]:
            best[r["dtype"], r["threads"]] = max(best.get((r["dtype"], r["threads"]), 0.0), r["gflops"])
    ceilings = {}  # dtype -> (GFLOP/s, threads): the best rate, at whichever thread count gave it
    for (dt, th), rate in best.items():
        if dt not in ceilings or rate > ceilings[dt][0]:
            ceilings[dt] = (rate, th)
    ceiling, ceiling_threads = ceilings["float32"]
    for size, step in steps.items():
        n = args.points or POINTS[size]
        f = counted_flops(size, counts, n)
        achieved = f["forward_backward"] / step["median_s"] / 1e9
        bf16_ceiling = ceilings["bfloat16"][0] if step["bf16"] else None
        models.append({"size": size, "points_per_part": n, "batch": args.batch, "variant": args.variant,
                       "bf16": step["bf16"], "compile": step["compile"],
                       "mean_parts": sum(counts) / len(counts),
                       "flops_forward_per_sample": f["forward"] / args.batch,
                       "flops_forward_backward_per_sample": f["forward_backward"] / args.batch,
                       "step_s": step["median_s"], "step_cpu_s": step["cpu_median_s"],
                       "achieved_gflops": achieved, "ceiling_gflops": ceiling,
                       "fraction_of_ceiling": achieved / ceiling,
                       "bf16_ceiling_gflops": bf16_ceiling,
                       "fraction_of_bf16_ceiling": None if bf16_ceiling is None else achieved / bf16_ceiling})

    print(record.header())
    print("matmul through torch (torch.mm), median of", args.repeats)
    print_table(["shape", "dtype", "threads", "time (ms)", "GFLOP/s"],
                [[r["shape"], r["dtype"], r["threads"], 1000 * r["median_s"], r["gflops"]] for r in matmul])
    bf16_note = (f"; bf16 ceiling {ceilings['bfloat16'][0]:.0f} GFLOP/s ({ceilings['bfloat16'][1]} thread(s))"
                 if "bfloat16" in ceilings else "")
    print(f"\nmodel FLOPs (FlopCounterMode) per sample at {sum(counts) / len(counts):.3f} parts; training step "
          f"({args.variant}) at batch {args.batch}, {step_threads} threads; ceiling = the best float32 square "
          f"matmul ({ceiling:.0f} GFLOP/s, {ceiling_threads} thread(s)){bf16_note}")
    print_table(["size", "points", "bf16", "compile", "fwd GFLOP", "fwd+bwd GFLOP", "step (s)", "achieved GFLOP/s",
                 "of fp32 ceiling", "of bf16 ceiling"],
                [[m["size"], m["points_per_part"], m["bf16"], m["compile"], m["flops_forward_per_sample"] / 1e9,
                  m["flops_forward_backward_per_sample"] / 1e9, m["step_s"], m["achieved_gflops"],
                  f"{100 * m['fraction_of_ceiling']:.1f} %",
                  "-" if m["fraction_of_bf16_ceiling"] is None else f"{100 * m['fraction_of_bf16_ceiling']:.1f} %"]
                 for m in models])
    record["step_threads"] = step_threads
    record["mean_parts_per_shape"] = mean
    record["batch_part_counts"] = counts
    record["matmul"] = matmul
    record["variant"] = args.variant
    record["best_square_gflops"] = {f"{dt} {th}": v for (dt, th), v in best.items()}
    record["ceiling_gflops"], record["ceiling_threads"] = ceiling, ceiling_threads
    record["bf16_ceiling_gflops"] = ceilings["bfloat16"][0] if "bfloat16" in ceilings else None
    record["models"] = models
    record.write(args.out or default_out("ceiling", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
