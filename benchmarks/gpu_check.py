"""GPU check: the training-step and inference benchmarks on CUDA, and CUDA results equal to CPU ones.

1. Equality (float32, TF32 off): for each model (the shipped ``quickstart`` weights; ``paper-d256``
   and ``paper-d512`` with random weights and a randomised pose head, so the poses depend on the
   input) the same weights and the same batch on the CPU and on CUDA: the predicted poses of a
   training-mode forward, the loss (matching included), the gradient norms (all parameters, and the
   part encoder, transformer and pose head separately), the loss of a second batch after one Adam
   step, and the eval-mode predicted poses. Each must agree to ``--rtol`` (1e-3) relative: for a
   scalar ``|cuda - cpu| / |cpu|``, for poses ``||cuda - cpu|| / ||cpu||`` (Frobenius).
2. Timings on CUDA: ``bench_train_step.train_steps`` (packed, default, padded, bf16; batch 16 and 128) and
   ``bench_inference.inference_timings`` (batch 1 latency, batch 16/64/256 throughput).

Prints tables, writes JSON (``--out``, default ``benchmarks/results/gpu_check.json``) and exits 1 when
any value differs. Without CUDA it says so, runs the same code on the CPU against itself at tiny
sizes (a smoke check of this script) and exits 0. Run through ``benchmarks/gpu_check.sh``.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from bench_inference import inference_timings, load_predictor
from bench_train_step import MATCH_POINTS, VARIANTS, grad_norm, train_steps
from benchlib import RunRecord, default_out, make_model, part_counts, print_table, random_batch
from torch import nn

from spaformer.engine.checkpoint import load_checkpoint
from spaformer.engine.weights import shipped_checkpoint
from spaformer.scoring.losses import assembly_loss

POINTS = {"quickstart": 256, "paper-d256": 1000, "paper-d512": 1000}


def strict_float32() -> None:
    """No TF32 on CUDA: float32 products in full float32, so CPU and CUDA can agree to 1e-3."""
    torch.set_float32_matmul_precision("highest")
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False


def check_model(size: str, seed: int = 0) -> nn.Module:
    """The model compared across devices: shipped weights for ``quickstart`` (no dropout), else random
    weights, dropout off (its random masks differ between devices) and a randomised pose head (its
    output layers start at zero, which would make every pose the identity)."""
    if size == "quickstart":
        model = load_checkpoint(shipped_checkpoint("quickstart")).build_model()
        if model.cfg.dropout:
            raise ValueError(f"the shipped quickstart model has dropout {model.cfg.dropout}: its training-mode "
                             "outputs are random and cannot be compared across devices")
        return model
    model = make_model(size, seed, overrides=["model.dropout=0.0"])
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for layer in (model.head.translation, model.head.rotation):
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=g) * 0.05)
    return model


def part_grad_norms(model: nn.Module) -> dict[str, float]:
    """Gradient norms: all parameters, the part tokenizer (PointNet + projection), the transformer, the head."""
    return {"grad_norm": grad_norm(model), "grad_norm_tokenizer": grad_norm(model.tokenizer),
            "grad_norm_transformer": grad_norm(model.encoder), "grad_norm_head": grad_norm(model.head)}


def run_on(model: nn.Module, batches: list, device: torch.device) -> dict[str, Any]:
    """One training step and one inference on ``device`` (a copy of ``model``); values on the CPU."""
    net = copy.deepcopy(model).to(device)
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1.5e-4)
    b0, b1 = (b.to(device) for b in batches)
    pred = net(b0)
    loss = assembly_loss(pred, b0, match_points=MATCH_POINTS)["total"]
    opt.zero_grad()
    loss.backward()
    out: dict[str, Any] = {"train_poses": pred.detach().cpu(), "loss": float(loss.detach()), **part_grad_norms(net)}
    opt.step()
    out["loss_after_step"] = float(assembly_loss(net(b1), b1, match_points=MATCH_POINTS)["total"].detach())
    net.eval()
    with torch.no_grad():
        out["eval_poses"] = net.predict(b0).cpu()
    return out


def relative(a: Any, b: Any) -> float:
    """|a - b| / |b| for scalars, ||a - b|| / ||b|| for tensors (b: the CPU reference)."""
    if isinstance(a, torch.Tensor):
        return float((a.double() - b.double()).norm() / b.double().norm().clamp_min(1e-30))
    return abs(a - b) / max(abs(b), 1e-30)


def compare(size: str, device: torch.device, batch_size: int, points: int | None, pool: np.ndarray,
            seed: int = 0) -> list[dict[str, Any]]:
    """CPU vs ``device`` on the same weights and batches: one row per compared value."""
    n = points or POINTS[size]
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    batches = [random_batch(rng.choice(pool, batch_size).tolist(), n, gen) for _ in range(2)]
    model = check_model(size, seed)
    ref = run_on(model, batches, torch.device("cpu"))
    got = run_on(model, batches, device)
    return [{"size": size, "value": k, "cpu": _summary(ref[k]), "device": _summary(got[k]),
             "rel_diff": relative(got[k], ref[k])} for k in ref]


def _summary(v: Any) -> float:
    return float(v.double().norm()) if isinstance(v, torch.Tensor) else float(v)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtol", type=float, default=1e-3)
    parser.add_argument("--sizes", nargs="+", default=["quickstart", "paper-d256", "paper-d512"], choices=list(POINTS))
    parser.add_argument("--check-batch", type=int, default=16, help="shapes in the compared batches")
    parser.add_argument("--train-batch", type=int, nargs="+", default=[16, 128])
    parser.add_argument("--infer-batch", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--data", default=None, help="dataset whose part counts are used "
                        "(default: the synthetic quickstart distribution)")
    parser.add_argument("--cpu-smoke", action="store_true", help="run the CPU-only smoke check even with CUDA")
    parser.add_argument("--out", type=Path, default=None, help="JSON (default: results/gpu_check.json; "
                        "the CPU smoke check: results/quick/gpu_check.json)")
    args = parser.parse_args(argv)
    strict_float32()
    pool = part_counts(args.data)
    cuda = torch.cuda.is_available() and not args.cpu_smoke
    if cuda:
        device = torch.device("cuda")
        name = torch.cuda.get_device_name(0)
        points, sizes = None, args.sizes
        train_sizes, train_batches, infer_batches = ["paper-d256", "paper-d512"], args.train_batch, args.infer_batch
        repeats, latency_shapes = args.repeats, 20
    else:
        print(f"CUDA is not available (torch {torch.__version__}, CUDA build: {torch.version.cuda}): "
              "no GPU check; a CPU-only smoke check of this script (CPU against CPU, tiny sizes) instead.")
        device, name = torch.device("cpu"), "none (CPU-only smoke check)"
        points, sizes, args.check_batch = 16, ["quickstart", "paper-d256"], 2  # d256: dropout must be off
        train_sizes, train_batches, infer_batches, repeats, latency_shapes = ["quickstart"], [2], [2], 1, 2
    record = RunRecord("GPU check: CUDA vs CPU equality, training step and inference on CUDA", "gpu_check.py", argv)
    record["device"] = name
    record["cuda"] = torch.version.cuda
    checks = [row for s in sizes for row in compare(s, device, args.check_batch, points, pool)]
    for row in checks:
        row["ok"] = row["rel_diff"] <= args.rtol
    train = []
    for s in train_sizes:
        for b in train_batches:
            for v in ("packed", "default", "padded", "bf16"):
                try:
                    r = train_steps(s, b, points or POINTS[s], pool, VARIANTS[v], repeats, device=device)
                except torch.cuda.OutOfMemoryError:
                    torch.cuda.empty_cache()
                    train.append({"size": s, "batch": b, "variant": v, "step_s": "out of memory",
                                  "samples_per_s": "-", "first_step_s": "-"})
                    continue
                train.append({"size": s, "batch": b, "variant": v, "step_s": r["median_s"],
                              "samples_per_s": b / r["median_s"], "first_step_s": r["first_step_s"]})
    infer = []
    for s in ("quickstart", "paper-d256") if cuda else ("quickstart",):
        predict, n = load_predictor(s, device)
        infer.append({"model": s, **inference_timings(predict, n, pool, latency_shapes, infer_batches, repeats,
                                                      device=device, points=points)})
    print(record.header())
    print(f"device: {name}; equality: {device} vs cpu, relative tolerance {args.rtol:g}")
    print_table(["model", "value", "cpu", str(device), "rel diff", "ok"],
                [[c["size"], c["value"], c["cpu"], c["device"], f"{c['rel_diff']:.1e}", "yes" if c["ok"] else "NO"]
                 for c in checks])
    print(f"\ntraining step on {device}")
    print_table(["size", "batch", "variant", "step (s)", "shapes/s", "first step (s)"],
                [[t["size"], t["batch"], t["variant"], t["step_s"], t["samples_per_s"], t["first_step_s"]]
                 for t in train])
    print(f"\ninference on {device}")
    rows = []
    for r in infer:
        rows.append([r["model"], r["points_per_part"], 1, 1000 * r["latency_batch1_median_s"],
                     1 / r["latency_batch1_median_s"]])
        rows += [[r["model"], r["points_per_part"], t["batch"], 1000 * t["median_s"], t["shapes_per_s"]]
                 for t in r["throughput"]]
    print_table(["model", "points", "batch", "ms per batch", "shapes/s"], rows)
    record["rtol"] = args.rtol
    record["checks"] = checks
    record["train_step"] = train
    record["inference"] = infer
    bad = [c for c in checks if not c["ok"]]
    record["passed"] = not bad
    record.write(args.out or default_out("gpu_check", quick=not cuda))
    if bad:
        print(f"MISMATCH: {len(bad)} value(s) differ by more than {args.rtol:g}: "
              + ", ".join(f"{c['size']} {c['value']} ({c['rel_diff']:.1e})" for c in bad), file=sys.stderr)
        return 1
    print("all values agree" + ("" if cuda else " (CPU against CPU: a smoke check only; no GPU was checked)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
