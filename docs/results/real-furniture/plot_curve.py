"""The general model's learning curve against optimizer updates: validation PA of its two synthetic
validation splits (from the run's ``metrics.csv``) and PA on the real objects (one ``evaluate``
report per saved snapshot). The real objects are a test set: they are plotted, never used to pick
a checkpoint or a setting.

    python docs/results/real-furniture/plot_curve.py RUN_DIR OUT.png EVAL_DIR...

It also prints the curve as a Markdown table (one row per validation).
Every ``EVAL_DIR`` is an ``evaluate --out`` directory of a snapshot; its updates are read from the
checkpoint it evaluated (``meta.predictor`` of ``metrics.json``, a checkpoint directory).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_validations(run_dir: Path) -> list[dict[str, str]]:
    """The rows of the run's ``metrics.csv`` that hold a validation (``val_PA`` set)."""
    with open(run_dir / "metrics.csv", newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("val_PA")]


def pa_columns(rows: list[dict[str, str]]) -> list[str]:
    """``val_PA`` (the mix's weighted PA) and then every ``val_PA@<dataset>`` column."""
    return ["val_PA"] + [c for c in rows[0] if c.startswith("val_PA@")]


def validation_curves(rows: list[dict[str, str]]) -> dict[str, list[tuple[int, float]]]:
    """{column: [(updates, PA %)]} of every ``val_PA@<dataset>`` column (else ``val_PA``)."""
    columns = pa_columns(rows)[1:] or ["val_PA"]
    return {c: [(int(r["step"]), float(r[c])) for r in rows if r.get(c)] for c in columns}


def test_points(eval_dirs: list[Path]) -> list[tuple[int, float]]:
    """[(updates, PA %)] of ``evaluate`` reports, sorted by updates."""
    points = []
    for d in eval_dirs:
        report = json.loads((d / "metrics.json").read_text())
        ckpt = Path(report["meta"]["predictor"])
        step = json.loads((ckpt / "checkpoint.json").read_text())["step"]
        points.append((int(step), float(report["summary"]["overall"]["PA"])))
    return sorted(points)


def curve_table(rows: list[dict[str, str]], tests: list[tuple[int, float]]) -> str:
    """The validation PA columns (the mix's weighted ``val_PA`` first) and the test PA of the
    snapshot of the same step, one Markdown row per validation."""
    columns = pa_columns(rows)
    test = dict(tests)
    names = ["mix" if c == "val_PA" else c.replace("val_PA@", "") for c in columns]
    lines = ["| updates | " + " | ".join(f"val PA {n} %" for n in names) + " | real objects PA % |",
             "|---:|" + "---:|" * (len(columns) + 1)]
    for r in rows:
        step = int(r["step"])
        real = f"{test[step]:.2f}" if step in test else ""
        lines.append(f"| {step:,} | " + " | ".join(f"{float(r[c]):.2f}" for c in columns) + f" | {real} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("eval_dirs", type=Path, nargs="*")
    args = ap.parse_args()
    rows = read_validations(args.run_dir)
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    for column, pts in validation_curves(rows).items():
        ax.plot(*zip(*pts, strict=True), marker=".", label=column.replace("val_PA@", "validation: "))
    tests = test_points(args.eval_dirs)
    if tests:
        ax.plot(*zip(*tests, strict=True), marker="o", color="black", label="58 real objects (test)")
    ax.set_xlabel("optimizer updates")
    ax.set_ylabel("PA %")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")
    print(curve_table(rows, tests))


if __name__ == "__main__":
    main()
