"""Where a training step's time goes: forward, matching, the loss's two chamfers, backward, Adam.

Each phase is timed on its own, in the order a step runs them, on the batches of
``bench_train_step.py`` (part counts of the synthetic quickstart distribution). The loss is split
into its pieces by calling them as :func:`spaformer.scoring.losses.assembly_loss` does: the group
matching (no gradient), the rotation term's chamfer of the rotated parts, the shape term's chamfer
of the assembled shapes; the translation term is a subtraction and is counted in the loss total.
``--step`` runs the step as ``spaformer train``'s default resolves it for a long run
(``default``), or float32 eager (``fp32``), with the loss's KD-tree searches on ``--search-threads``
threads (default: torch's thread count, as the trainer does). Prints medians (ms per step) and
writes JSON to ``benchmarks/results/profile_train_step.json``.

    python benchmarks/profile_train_step.py --size paper-d256 --batch 16 --points 1000
    python benchmarks/profile_train_step.py --size quickstart --batch 32 --points 256 --search-threads 1
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from bench_train_step import MATCH_POINTS
from benchlib import RunRecord, default_out, make_model, part_counts, print_table, random_batch, set_threads

from spaformer.engine.config import TrainConfig
from spaformer.engine.speed import configure_step
from spaformer.geometry.chamfer import chamfer_batched
from spaformer.geometry.rotation import quat_rotate
from spaformer.scoring.losses import LossWeights, assembled_shape_chamfer
from spaformer.scoring.matching import match_within_groups

PHASES = ("batch", "forward", "matching", "rotation chamfer", "shape chamfer", "loss total", "backward", "adam")


def profile(size: str, batch_size: int, n_points: int, step: str, search_threads: int | None,
            repeats: int, warmup: int, seed: int = 0) -> dict[str, float | int | str | bool]:
    """Median milliseconds of each phase of :data:`PHASES` over ``repeats`` steps after ``warmup``."""
    model = make_model(size, seed)
    cpu = torch.device("cpu")
    cfg = TrainConfig() if step == "default" else TrainConfig(bf16=False, compile=False)
    settings = configure_step(model, cfg, cpu, shapes=10_000 * batch_size)
    workers = settings.search_threads if search_threads is None else search_threads
    opt = torch.optim.Adam(model.parameters(), lr=1.5e-4)
    weights = LossWeights()
    pool = part_counts(None)
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    times: dict[str, list[float]] = {p: [] for p in PHASES}
    for i in range(warmup + repeats):
        t = [time.perf_counter()]
        batch = random_batch(rng.choice(pool, batch_size).tolist(), n_points, gen)
        t.append(time.perf_counter())
        with settings.autocast(cpu):
            pred = model(batch).float()
        t.append(time.perf_counter())
        perm = match_within_groups(pred, batch, MATCH_POINTS, 0, workers)
        gt = batch.poses[perm.long()].float()
        t.append(time.perf_counter())
        points = batch.points.float()
        rotation = chamfer_batched(quat_rotate(pred[:, 3:], points), quat_rotate(gt[:, 3:], points),
                                   workers=workers).mean()
        t.append(time.perf_counter())
        shape = assembled_shape_chamfer(pred, gt, points, batch.part_offsets, workers).mean()
        t.append(time.perf_counter())
        translation = (pred[:, :3] - gt[:, :3]).square().sum(-1).mean()
        total = weights.translation * translation + weights.rotation * rotation + weights.shape * shape
        t.append(time.perf_counter())
        opt.zero_grad(set_to_none=True)
        total.backward()
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        if i >= warmup:
            for phase, a, b in zip(PHASES, t[:-1], t[1:], strict=True):
                times[phase].append(1000 * (b - a))
    out: dict[str, float | int | str | bool] = {"size": size, "batch": batch_size, "points_per_part": n_points,
                                                "step": step, "bf16": settings.bf16, "compile": settings.compile,
                                                "search_threads": workers}
    out.update({f"{p}_ms": statistics.median(v) for p, v in times.items()})
    out["step_ms"] = sum(float(out[f"{p}_ms"]) for p in PHASES)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="paper-d256", help="model size (benchlib.MODEL_SIZES)")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--points", type=int, default=1000)
    parser.add_argument("--step", nargs="+", default=["fp32", "default"], choices=["fp32", "default"])
    parser.add_argument("--search-threads", type=int, default=None,
                        help="threads of the loss's KD-tree searches (default: torch's, as spaformer train)")
    parser.add_argument("--repeats", type=int, default=6)
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps first (compilation included)")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--quick", action="store_true", help="smoke run: quickstart model, batch 2, 32 points")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.quick:
        args.size, args.batch, args.points, args.repeats, args.warmup, args.step = "quickstart", 2, 32, 1, 0, ["fp32"]
    set_threads(args.threads)
    record = RunRecord("SPAFormer training step, time per phase, CPU", "profile_train_step.py", argv)
    rows = [profile(args.size, args.batch, args.points, s, args.search_threads, args.repeats, args.warmup)
            for s in args.step]
    print(record.header())
    print(f"medians of {args.repeats} steps after {args.warmup} untimed ones, ms per step")
    print_table(["size", "batch", "step", "bf16", "compile", "search threads", *PHASES, "sum"],
                [[r["size"], r["batch"], r["step"], r["bf16"], r["compile"], r["search_threads"],
                  *(r[f"{p}_ms"] for p in PHASES), r["step_ms"]] for r in rows])
    record["results"] = rows
    record.write(args.out or default_out("profile_train_step", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
