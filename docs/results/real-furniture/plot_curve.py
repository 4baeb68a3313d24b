"""The general model's learning curve against optimizer updates: validation PA of its two synthetic
validation splits (from the run's ``metrics.csv``) and PA on the real objects (one ``evaluate``
report per saved snapshot). The real objects are a test set: they are plotted, never used to pick
a checkpoint or a setting.

    python docs/results/real-furniture/plot_curve.py RUN_DIR OUT.png EVAL_DIR...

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


def validation_curves(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """{column: [(updates, PA %)]} of every ``val_PA@<dataset>`` column with a value."""
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    columns = [c for c in rows[0] if c.startswith("val_PA@")] or ["val_PA"]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("eval_dirs", type=Path, nargs="*")
    args = ap.parse_args()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    for column, pts in validation_curves(args.run_dir).items():
        ax.plot(*zip(*pts, strict=True), marker=".", label=column.replace("val_PA@", "validation: "))
    if args.eval_dirs:
        ax.plot(*zip(*test_points(args.eval_dirs), strict=True), marker="o", color="black",
                label="58 real objects (test)")
    ax.set_xlabel("optimizer updates")
    ax.set_ylabel("PA %")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
