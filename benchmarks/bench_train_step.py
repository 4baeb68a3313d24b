"""Training step of the paper-size SPAFormer: `spaformer train`'s default vs padded parts, bf16, torch.compile.

One step = forward + matching + loss + backward + Adam, on a batch whose part counts are drawn from
the synthetic quickstart distribution (or ``--data DIR``'s). Variants, all from the same initial
weights on the same batches:

- ``packed``: float32, eager, the PointNet on the real parts only (the model as shipped);
- ``default``: exactly what ``spaformer train`` does with its default ``train`` and ``optim``
  settings in a run of ``--run-updates`` updates, resolved by the trainer's own code
  (:func:`spaformer.engine.speed.configure_step` of ``TrainConfig()``: bf16 autocast where the
  hardware has native bf16, ``torch.compile`` of the PointNet for runs long enough to repay it,
  the PointNet pool setting, the loss's KD-tree searches on torch's threads) and the default
  gradient clipping (``OptimConfig().grad_clip``); on a CPU without native bf16, in a short run
  at 1 thread, it is ``packed`` plus the clipping; the other variants search on 1 thread;
- ``fused``: ``packed`` with the fused PointNet pool (``train.fused_pointnet_pool=true``: the last
  per-point layer and the max-pool in chunks, recomputed in the backward pass; same numbers, less
  memory);
- ``padded``: the PointNet on ``max_parts`` parts per shape, padding included (as the published
  code does), the padded features dropped afterwards; otherwise identical;
- ``bf16``: ``packed`` under CPU (or CUDA) autocast to bfloat16 (the loss stays float32);
- ``compile``: ``packed`` with the PointNet compiled by ``torch.compile(dynamic=True)`` as
  ``train.compile=true`` does (it is most of the compute; the rest of the model has data-dependent
  shapes); its first steps compile;
- ``compile+bf16``: both; ``compile+bf16+fused``: all three.

Accuracy check, relative to ``packed``: the gradient norm of the first step (same weights, same
batch; the first loss itself is the same for all, since the pose head starts at the identity) and
the loss at the last step that every variant ran (after the same updates, on the same batch).
Prints a table and writes JSON (machine, versions, threads, load, CPU time, medians, the process's
peak resident memory) to ``benchmarks/results/train_step.json``. ``--no-reference`` skips the
``packed`` reference (e.g. to measure one variant's peak memory at batch 128 alone).

    python benchmarks/bench_train_step.py                       # d_model 256 and 512, batch 16
    python benchmarks/bench_train_step.py --batch 16 128 --variants packed bf16   # batch 128: slow on CPU
    python benchmarks/bench_train_step.py --sizes paper-d256 --variants padded default   # the issue's check
    python benchmarks/bench_train_step.py --quick               # a smoke run (tiny sizes)
"""

from __future__ import annotations

import argparse
import contextlib
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchlib import RunRecord, default_out, make_model, part_counts, print_table, random_batch, set_threads, sync
from torch import nn

from spaformer.engine.config import OptimConfig, TrainConfig
from spaformer.engine.speed import configure_step
from spaformer.scoring.losses import assembly_loss, hypothesis_loss

MATCH_POINTS = 100  # the paper config's matching subset


@dataclass(frozen=True)
class Variant:
    """How a step runs. trainer_default: bf16, compilation and the PointNet pool as ``spaformer
    train`` resolves them from ``TrainConfig()`` on the device (the other fields are then unused),
    and ``OptimConfig()``'s gradient clipping."""

    padded: bool = False
    bf16: bool = False
    compile: bool = False
    fused_pool: bool = False
    trainer_default: bool = False


VARIANTS: dict[str, Variant] = {
    "packed": Variant(),
    "default": Variant(trainer_default=True),
    "fused": Variant(fused_pool=True),
    "padded": Variant(padded=True),
    "bf16": Variant(bf16=True),
    "compile": Variant(compile=True),
    "compile+bf16": Variant(bf16=True, compile=True),
    "compile+bf16+fused": Variant(bf16=True, compile=True, fused_pool=True),
}


class PaddedPointNet(nn.Module):
    """Runs a PointNet on every shape padded to ``max_parts`` parts, then keeps the real rows.
    Set ``part_offsets`` (B+1,) before each call; (T, N, 3) -> (T, F)."""

    def __init__(self, encoder: nn.Module, max_parts: int):
        super().__init__()
        self.encoder, self.max_parts = encoder, max_parts
        self.part_offsets: torch.Tensor | None = None

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        counts = (self.part_offsets[1:] - self.part_offsets[:-1]).tolist()
        chunks, keep, row = [], [], 0
        for start, c in zip(self.part_offsets[:-1].tolist(), counts, strict=True):
            pad = points.new_zeros(self.max_parts - c, *points.shape[1:])
            chunks += [points[start:start + c], pad]
            keep += list(range(row, row + c))
            row += self.max_parts
        return self.encoder(torch.cat(chunks))[torch.tensor(keep, device=points.device)]


def autocast(device: torch.device, enabled: bool) -> contextlib.AbstractContextManager:
    return torch.autocast(device.type, dtype=torch.bfloat16) if enabled else contextlib.nullcontext()


def grad_norm(model: nn.Module) -> float:
    """The L2 norm of all parameter gradients together."""
    return float(torch.sqrt(sum((p.grad.double() ** 2).sum() for p in model.parameters() if p.grad is not None)))


def train_steps(size: str, batch_size: int, n_points: int, counts_pool: np.ndarray, variant: Variant,
                repeats: int, seed: int = 0, device: str | torch.device = "cpu",
                warmup: int = 1, counts: list[int] | None = None, progress: bool = False,
                run_updates: int = 10_000) -> dict[str, Any]:
    """Time ``repeats`` training steps of a fresh model of ``size`` after ``warmup`` untimed ones.

    Batches (CPU-generated from ``seed``, then moved to ``device``) and initial weights depend on
    ``seed`` only, so every variant and device sees the same inputs. Returns medians (wall, CPU),
    the first (warm-up) step's time, every step's loss and the first step's gradient norm.
    counts: every batch's part counts (then ``counts_pool`` and ``batch_size`` are unused).
    progress: print each step's time as it ends; run_updates: the length of the training run that
    the ``default`` variant's settings are resolved for.
    """
    dev = torch.device(device)
    model = make_model(size, seed).to(dev)
    params = sum(p.numel() for p in model.parameters())
    wrapper = None
    bf16, clip, compiled, searches = variant.bf16, None, variant.compile, 1
    if variant.trainer_default:  # what Trainer does, from the same code
        settings = configure_step(model, TrainConfig(), dev, shapes=run_updates * batch_size)
        bf16, clip, compiled = settings.bf16, OptimConfig().grad_clip, settings.compile
        searches = settings.search_threads
    else:
        configure_step(model, TrainConfig(bf16=False, fused_pointnet_pool=variant.fused_pool,
                                          compile=variant.compile), dev)
    if variant.padded:
        wrapper = PaddedPointNet(model.tokenizer.encoder, model.cfg.max_parts)
        model.tokenizer.encoder = wrapper
    if compiled:
        warmup = max(warmup, 2)  # the compilation, and dynamic shapes' recompilation at the second size
    opt = torch.optim.Adam(model.parameters(), lr=1.5e-4)
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    walls, cpus, losses, first_grad, first_step = [], [], [], None, None
    for step in range(warmup + repeats):
        sizes = counts if counts is not None else rng.choice(counts_pool, batch_size).tolist()
        batch = random_batch(sizes, n_points, gen).to(dev)
        if wrapper is not None:
            wrapper.part_offsets = batch.part_offsets
        sync(dev)
        c0, t0 = time.process_time(), time.perf_counter()
        with autocast(dev, bf16):
            pred = model(batch)
        if pred.ndim == 3:  # (T, K, 8): a model with pose hypotheses trains with their loss
            loss = hypothesis_loss(pred, batch, match_points=MATCH_POINTS, workers=searches)["total"]
        else:
            loss = assembly_loss(pred.float(), batch, match_points=MATCH_POINTS, workers=searches)["total"]
        opt.zero_grad()
        loss.backward()
        if first_grad is None:
            first_grad = grad_norm(model)
        if clip is not None:
            nn.utils.clip_grad_norm_(model.parameters(), clip)
        opt.step()
        sync(dev)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        losses.append(float(loss.detach()))
        if step == 0:
            first_step = wall
        if progress:
            print(f"  {size} batch {len(sizes)}: step {step + 1}/{warmup + repeats} {wall:.2f} s", flush=True)
        if step >= warmup:
            walls.append(wall)
            cpus.append(cpu)
    return {"params": params, "median_s": float(np.median(walls)), "cpu_median_s": float(np.median(cpus)),
            "first_step_s": first_step, "losses": losses, "first_grad_norm": first_grad, "bf16": bf16,
            "compile": compiled, "search_threads": searches,
            "fused_pool": any(getattr(m, "fused_pool", False) for m in model.modules())}


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e6


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["paper-d256", "paper-d512"],
                        help="model sizes (benchlib.MODEL_SIZES)")
    parser.add_argument("--batch", type=int, nargs="+", default=[16])
    parser.add_argument("--points", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=None,
                        help="untimed steps before the timed ones (default: 1; at least 2 where the PointNet "
                        "is compiled)")
    parser.add_argument("--variants", nargs="+", default=["packed", "default", "padded", "bf16", "compile", "fused"],
                        choices=list(VARIANTS))
    parser.add_argument("--no-reference", action="store_true",
                        help="do not add the packed float32 reference (speed-ups and accuracy are then not compared)")
    parser.add_argument("--progress", action="store_true", help="print each step's time as it ends")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--data", default=None, help="dataset whose part counts are used "
                        "(default: the synthetic quickstart distribution)")
    parser.add_argument("--quick", action="store_true", help="smoke run: quickstart model, batch 2, 32 points, "
                        "the default resolved for a 1-update run")
    parser.add_argument("--run-updates", type=int, default=10_000,
                        help="the training run length the default variant is resolved for, in updates at "
                        "the timed batch size (train.compile: auto compiles from 16,000 shapes; default: 10,000)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.quick:  # the default variant resolved for a short run: nothing compiles in a smoke run
        args.sizes, args.batch, args.points, args.repeats, args.run_updates = ["quickstart"], [2], 32, 1, 1
    set_threads(args.threads)
    if "packed" not in args.variants and not args.no_reference:
        args.variants = ["packed", *args.variants]  # the reference of the speed-ups and loss checks
    record = RunRecord("SPAFormer training step (forward + matching + loss + backward + Adam), CPU",
                       "bench_train_step.py", argv)
    pool = part_counts(args.data)
    rows = []
    for size in args.sizes:
        for b in args.batch:
            runs = {}
            for name in args.variants:
                v = VARIANTS[name]
                runs[name] = train_steps(size, b, args.points, pool, v, args.repeats,
                                         warmup=args.warmup if args.warmup is not None else 1,
                                         progress=args.progress, run_updates=args.run_updates)
            ref = runs.get("packed")
            last = min(len(r["losses"]) for r in runs.values()) - 1  # the same step (batch) for all
            for name, r in runs.items():
                row = {"size": size, "batch": b, "variant": name, "params": r["params"],
                       "bf16": r["bf16"], "compile": r["compile"], "fused_pool": r["fused_pool"],
                       "step_s": r["median_s"], "cpu_s": r["cpu_median_s"],
                       "first_step_s": r["first_step_s"], "samples_per_s": b / r["median_s"],
                       "loss_first": r["losses"][0], "speedup_vs_packed": None, "loss_first_rel_diff": None,
                       "loss_last_rel_diff": None, "grad_norm_rel_diff": None}
                if ref is not None:
                    row.update({"speedup_vs_packed": ref["median_s"] / r["median_s"],
                                "loss_first_rel_diff": rel(r["losses"][0], ref["losses"][0]),
                                "loss_last_rel_diff": rel(r["losses"][last], ref["losses"][last]),
                                "grad_norm_rel_diff": rel(r["first_grad_norm"], ref["first_grad_norm"])})
                rows.append(row)
    print(record.header())
    print(f"{args.points} points per part; part counts: {args.data or 'synthetic quickstart distribution'} "
          f"(mean {pool.mean():.2f}); medians of {args.repeats} steps after warm-up")
    print_table(["size", "batch", "variant", "params", "step (s)", "cpu (s)", "first (s)", "shapes/s",
                 "vs packed", "rel diff: grad norm, last loss"],
                [[r["size"], r["batch"], r["variant"], r["params"], r["step_s"], r["cpu_s"], r["first_step_s"],
                  r["samples_per_s"], "-" if r["speedup_vs_packed"] is None else f"{r['speedup_vs_packed']:.2f}x",
                  "-" if r["grad_norm_rel_diff"] is None else
                  f"{r['grad_norm_rel_diff']:.1e}, {r['loss_last_rel_diff']:.1e}"] for r in rows])
    print("vs packed > 1: faster than packed float32 eager. padded's loss differs by design: its batch-norm "
          "statistics include the padding.")
    record["points_per_part"] = args.points
    record["repeats"] = args.repeats
    record["warmup"] = args.warmup
    record["run_updates"] = args.run_updates
    record["part_counts"] = args.data or "synthetic quickstart distribution"
    record["mean_parts_per_shape"] = float(pool.mean())
    record["results"] = rows
    peak = peak_rss_mb()  # of the whole process: every variant above, data set-up included
    record["peak_rss_mb"] = peak
    print(f"peak resident memory of this process: {peak:,.0f} MB")
    record.write(args.out or default_out("train_step", args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
