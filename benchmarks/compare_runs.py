"""Training runs side by side: wall time per epoch, validation PA against updates, test PA.

For the equal-accuracy check of a new training default (issue 18): the same config and seed,
trained before and after the change on the same machine. Reads each run directory's
``metrics.csv`` (and ``eval/test/metrics.json`` when the run was evaluated, as ``spaformer
quickstart`` does), prints a Markdown table and writes a two-panel PNG (training loss and
validation PA against optimizer updates).

    python benchmarks/compare_runs.py before=runs/issue18/before2 after=runs/issue18/after \\
        --out docs/images/performance_quickstart_before_after.png
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_run(run_dir: Path) -> dict[str, Any]:
    """Epoch rows of ``metrics.csv`` and the test PA (None when not evaluated) of one run."""
    metrics = run_dir / "metrics.csv"
    if not metrics.is_file():
        raise FileNotFoundError(f"{run_dir}: no metrics.csv (not a training run directory)")
    with open(metrics, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{metrics}: no epoch rows")
    test = run_dir / "eval" / "test" / "metrics.json"
    test_pa = json.loads(test.read_text())["summary"]["overall"]["PA"] if test.is_file() else None
    return {"rows": rows, "test_PA": test_pa}


def summary(run: dict[str, Any]) -> dict[str, Any]:
    """Epoch seconds (sum, median), last and best validation PA, test PA of a run."""
    rows = run["rows"]
    seconds = [float(r["epoch_seconds"]) for r in rows]
    vals = [(int(r["step"]), float(r["val_PA"])) for r in rows if r.get("val_PA")]
    return {"epochs": len(rows), "updates": int(rows[-1]["step"]), "train_s": sum(seconds),
            "median_epoch_s": statistics.median(seconds), "last_val_PA": vals[-1][1] if vals else None,
            "best_val_PA": max(v for _, v in vals) if vals else None, "test_PA": run["test_PA"]}


def plot(runs: dict[str, dict[str, Any]], out: Path) -> None:
    fig, (loss_ax, pa_ax) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, run in runs.items():
        rows = run["rows"]
        loss_ax.plot([int(r["step"]) for r in rows], [float(r["train_total"]) for r in rows], label=label)
        vals = [r for r in rows if r.get("val_PA")]
        pa_ax.plot([int(r["step"]) for r in vals], [float(r["val_PA"]) for r in vals], marker="o", label=label)
    loss_ax.set(xlabel="optimizer updates", ylabel="training loss (total)", title="training loss")
    pa_ax.set(xlabel="optimizer updates", ylabel="validation PA (%)", title="validation part accuracy")
    for ax in (loss_ax, pa_ax):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR", help="runs to compare, each labelled")
    parser.add_argument("--out", type=Path, default=None, help="PNG of the curves (default: none)")
    args = parser.parse_args(argv)
    runs = {}
    for spec in args.runs:
        label, sep, path = spec.partition("=")
        if not sep or not label or not path:
            parser.error(f"{spec!r}: expected LABEL=RUN_DIR")
        runs[label] = read_run(Path(path))

    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    print("| run | epochs | updates | training time (s, sum of epochs) | median epoch (s) | last val PA | "
          "best val PA | test PA |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for label, run in runs.items():
        s = summary(run)
        print(f"| {label} | {s['epochs']} | {s['updates']} | {s['train_s']:.1f} | {s['median_epoch_s']:.2f} | "
              f"{fmt(s['last_val_PA'])} | {fmt(s['best_val_PA'])} | {fmt(s['test_PA'])} |")
    if args.out is not None:
        plot(runs, args.out)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
