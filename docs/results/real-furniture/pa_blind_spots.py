"""Parts that PA counts as correct although they are turned far from their ground truth.

PA thresholds the part chamfer at 0.01 (the paper's protocol). For a large open part, a frame or a
U, a wrong half turn can keep most of its points on the ground truth's and pass (docs/metrics.md,
"What PA does not see"). This script evaluates a checkpoint exactly as ``spaformer evaluate`` does
(same matching, same part chamfers) and, for every PA-correct part, the symmetric rotation error
(``rot_err_sym_deg``: up to the part's own mirror-pair half turns). It prints how many correct parts
are turned by more than 45 and 90 degrees, by part size, and the worst ones.

    python docs/results/real-furniture/pa_blind_spots.py general data/furniture --split test --order diagonal
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from script_args import checkpoint_parser

from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.scoring.metrics import PA_THRESHOLD, symmetric_rotation_error_deg


def correct_part_rotations(checkpoint: str, data: str, split: str, order: str) -> list[dict]:
    """One row per part of ``split``: its shape, part chamfer, symmetric rotation error (degrees),
    largest canonical extent (normalised shape units) and whether PA counts it correct."""
    setup = checkpoint_evaluation(checkpoint, order)
    predict = setup.predict
    seen: list[tuple] = []

    def recording(batch):
        pred = predict(batch)
        seen.append((batch, pred.detach().float().cpu()))
        return pred

    report = evaluate_dataset(recording, open_dataset(data), split, setup.order, progress=False,
                              inputs=setup.inputs)
    records = iter(report.records)
    rows = []
    for batch, pred in seen:
        for shape in batch.shape_slices:
            rec = next(records)
            lo = shape.start
            gt_slots = [lo + int(m) for m in rec.matching]
            slots = list(range(lo, shape.stop))
            err = symmetric_rotation_error_deg(pred[slots, 3:], batch.poses[gt_slots, 3:].float(),
                                               batch.sym[gt_slots])
            extent = (batch.points[gt_slots].amax(1) - batch.points[gt_slots].amin(1)).amax(1)
            for k, s in enumerate(slots):
                rows.append({"shape": rec.shape_id, "slot": s - lo, "cd": rec.part_cd[k],
                             "rot_err_sym_deg": float(err[k]), "extent": float(extent[k]),
                             "correct": rec.part_cd[k] < PA_THRESHOLD})
    return rows


def share(n: int, total: int) -> str:
    """``n`` and its percentage of ``total``."""
    return f"{n} ({100 * n / total:.1f} %)" if total else "0"


def main(argv: list[str] | None = None) -> int:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--worst", type=int, default=8, help="list this many of the most turned correct parts")
    args = parser.parse_args(argv)
    rows = correct_part_rotations(args.checkpoint, args.dataset, args.split, args.order)
    correct = [r for r in rows if r["correct"]]
    print(f"{len(rows)} parts, {len(correct)} PA-correct ({100 * len(correct) / len(rows):.2f} %)")
    print("| largest extent | PA-correct parts | turned > 45 deg | turned > 90 deg |")
    print("| --- | ---: | ---: | ---: |")
    bins = [(0.0, 0.25), (0.25, 0.5), (0.5, np.inf)]
    for lo, hi in [*bins, (0.0, np.inf)]:
        sel = [r for r in correct if lo <= r["extent"] < hi]
        n45 = sum(r["rot_err_sym_deg"] > 45 for r in sel)
        n90 = sum(r["rot_err_sym_deg"] > 90 for r in sel)
        label = "all" if (lo, hi) == (0.0, np.inf) else f"{lo:g} to {hi:g}"
        print(f"| {label} | {len(sel)} | {share(n45, len(sel))} | {share(n90, len(sel))} |")
    print(f"\nthe {args.worst} most turned PA-correct parts:")
    for r in sorted(correct, key=lambda r: -r["rot_err_sym_deg"])[: args.worst]:
        print(f"  {r['shape']} slot {r['slot']}: turned {r['rot_err_sym_deg']:.0f} deg, part chamfer {r['cd']:.4f}, "
              f"largest extent {r['extent']:.2f}")
    return 0


if __name__ == "__main__":
    with torch.no_grad():
        sys.exit(main())
