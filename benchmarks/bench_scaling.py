"""How the training-step cost grows with parts per shape, points per part and batch size (a plot).

From a base point (``--base-parts`` parts per shape, ``--base-points`` points per part, batch
``--base-batch``), one quantity at a time is swept with the other two at their base values. Every
shape of a batch has the same part count. One step = forward + matching + loss + backward + Adam
(``bench_train_step.train_steps``), float32, eager, the ``--size`` model (default: the quickstart
model, so that the sweep fits a few minutes on a CPU). Prints a table, writes JSON to
``benchmarks/results/scaling.json`` and the plot to ``docs/images/performance_scaling.png`` (log-log,
with a dashed line proportional to the swept quantity through the base point).

    python benchmarks/bench_scaling.py
    python benchmarks/bench_scaling.py --size paper-d256 --base-points 1000
    python benchmarks/bench_scaling.py --quick
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bench_train_step import Variant, train_steps
from benchlib import MODEL_SIZES, RunRecord, default_out, print_table, set_threads

PLOT = Path(__file__).resolve().parents[1] / "docs" / "images" / "performance_scaling.png"
AXES = ("parts", "points", "batch")
LABELS = {"parts": "parts per shape", "points": "points per part", "batch": "batch size (shapes)"}


def step_cost(size: str, parts: int, points: int, batch: int, repeats: int) -> dict[str, Any]:
    r = train_steps(size, batch, points, None, Variant(), repeats, counts=[parts] * batch)
    return {"parts": parts, "points": points, "batch": batch, "step_s": r["median_s"],
            "cpu_s": r["cpu_median_s"], "us_per_point": 1e6 * r["median_s"] / (parts * points * batch)}


def plot(rows: list[dict[str, Any]], base: dict[str, int], size: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    base_s = next((r["step_s"] for r in rows if all(r[k] == base[k] for k in AXES)), None)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, axis in zip(axes, AXES, strict=True):
        pts = sorted((r[axis], r["step_s"]) for r in rows if r["sweep"] == axis)
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        ax.loglog(xs, ys, "o-", label="measured")
        if base_s is not None and xs:
            ax.loglog(xs, [base_s * x / base[axis] for x in xs], "--", color="gray", label="proportional")
        ax.set_xticks(xs, [str(x) for x in xs])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(LABELS[axis])
        ax.grid(True, which="both", alpha=0.3)
        others = ", ".join(f"{LABELS[k].split(' ')[0]} {base[k]}" for k in AXES if k != axis)
        ax.set_title(f"{others}", fontsize=9)
    axes[0].set_ylabel("training step (s)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"SPAFormer training-step cost ({size} model, CPU, float32)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="quickstart", choices=list(MODEL_SIZES))
    parser.add_argument("--base-parts", type=int, default=8)
    parser.add_argument("--base-points", type=int, default=256)
    parser.add_argument("--base-batch", type=int, default=8)
    parser.add_argument("--parts", type=int, nargs="+", default=[2, 5, 10, 20])
    parser.add_argument("--points", type=int, nargs="+", default=[64, 128, 512, 1000])
    parser.add_argument("--batch", type=int, nargs="+", default=[2, 4, 16, 32])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--quick", action="store_true", help="smoke run: tiny sweeps")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help=f"the PNG (default: {PLOT}; --quick: next "
                        "to the JSON)")
    args = parser.parse_args(argv)
    if args.quick:
        args.base_parts, args.base_points, args.base_batch, args.repeats = 3, 16, 2, 1
        args.parts, args.points, args.batch = [2], [32], [1]
    set_threads(args.threads)
    record = RunRecord("training-step cost vs parts per shape, points per part, batch size; CPU, float32",
                       "bench_scaling.py", argv)
    base = {"parts": args.base_parts, "points": args.base_points, "batch": args.base_batch}
    rows = [{"sweep": "base", **step_cost(args.size, *base.values(), args.repeats)}]
    for axis, values in (("parts", args.parts), ("points", args.points), ("batch", args.batch)):
        for v in values:
            point = {**base, axis: v}
            rows.append({"sweep": axis, **step_cost(args.size, point["parts"], point["points"], point["batch"],
                                                    args.repeats)})
    # The base point belongs to every sweep's curve.
    rows += [{**rows[0], "sweep": axis} for axis in AXES]
    rows.pop(0)
    print(record.header())
    print(f"{args.size} model; base: {base}; medians of {args.repeats} steps after one warm-up")
    print_table(["sweep", "parts", "points", "batch", "step (s)", "cpu (s)", "us per point"],
                [[r["sweep"], r["parts"], r["points"], r["batch"], r["step_s"], r["cpu_s"], r["us_per_point"]]
                 for r in sorted(rows, key=lambda r: (AXES.index(r["sweep"]), r[r["sweep"]]))])
    out = args.out or default_out("scaling", args.quick)
    png = args.plot or (out.with_suffix(".png") if args.quick else PLOT)
    record["size"] = args.size
    record["base"] = base
    record["repeats"] = args.repeats
    record["results"] = rows
    record["plot"] = plot(rows, base, args.size, png).name
    record.write(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
