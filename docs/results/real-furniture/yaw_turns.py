"""How much of a model's loss is the dataset's choice of which horizontal side is the front.

    python docs/results/real-furniture/yaw_turns.py CHECKPOINT DATASET [--split test] [--order diagonal]

The model's input (parts in their canonical frames, in any pose) says nothing about which way the
ground truth's assembled object faces about the vertical (y, up): the model can only learn the
convention of its training sets (every synthetic and ShapeAssembly table and cabinet is wider
along x than deep along z, nearly). A test set whose objects face other ways scores a correct
assembly as wrong. This script scores the model's poses as ``spaformer evaluate`` does (same
protocol, order and inputs) four times: with the whole predicted assembly turned by 0, 90, 180
and 270 degrees about the vertical through its predicted centroid. Per shape it keeps the turn
whose assembled shape is nearest the ground truth by shape chamfer distance (SCD, not by PA, so
the choice is not the maximum of four PA draws), and prints:

- PA / CA / SR / SCD of the model as it is and with each shape's nearest turn;
- how many shapes each turn was nearest for, and per category PA both ways;
- the shapes whose nearest turn is not 0, with their parts placed both ways.

This is a diagnostic: the nearest turn uses the ground truth, so the second row is not a score of
a predictor. ``spaformer evaluate`` never turns anything.
"""

from __future__ import annotations

import math

import torch
from script_args import checkpoint_parser
from torch import Tensor
from upright import turned

from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.geometry.rotation import axis_angle_to_quat
from spaformer.scoring.metrics import aggregate

QUARTER_TURNS = (0, 1, 2, 3)


def quarter_turn_about_vertical(quarters: int) -> Tensor:
    """Quaternion (4,) of ``quarters`` x 90 degrees about the vertical (y) axis."""
    return axis_angle_to_quat(torch.tensor([0.0, 1.0, 0.0]), torch.tensor(math.pi / 2 * quarters))


def main() -> None:
    ap = checkpoint_parser(__doc__)
    args = ap.parse_args()
    setup = checkpoint_evaluation(args.checkpoint, args.order)
    store = open_dataset(args.dataset)
    cache: dict = {}
    runs = [evaluate_dataset(turned(setup.predict, quarter_turn_about_vertical(k), cache), store, args.split,
                             setup.order, progress=False, inputs=setup.inputs).records for k in QUARTER_TURNS]
    nearest = [min(QUARTER_TURNS, key=lambda k: runs[k][i].scd) for i in range(len(runs[0]))]
    chosen = [runs[k][i] for i, k in enumerate(nearest)]
    model, nearest_turn = aggregate(runs[0]), aggregate(chosen)
    rows = {"model": model["overall"], "nearest quarter turn (by SCD)": nearest_turn["overall"]}
    print(f"{args.dataset} --split {args.split}, order {args.order}: {len(chosen)} shapes")
    print("\n| poses | PA % | CA % | SR % | SCD x1e3 |\n|---|---:|---:|---:|---:|")
    for name, s in rows.items():
        print(f"| {name} | {s['PA']:.2f} | {s['CA']:.2f} | {s['SR']:.2f} | {s['SCD']:.2f} |")
    print("\nshapes nearest per turn: " + ", ".join(f"{90 * k} deg {nearest.count(k)}" for k in QUARTER_TURNS))
    cats = list(model["per_category"])
    print("\n| poses | " + " | ".join(cats) + " |\n|---|" + "---:|" * len(cats))
    for name, summary in (("model", model), ("nearest quarter turn", nearest_turn)):
        print(f"| {name} | " + " | ".join(f"{summary['per_category'][c]['PA']:.1f}" for c in cats) + " |")
    moved = [(runs[0][i], chosen[i], k) for i, k in enumerate(nearest) if k]
    if moved:
        print("\nshapes whose nearest turn is not 0 (parts placed: as predicted -> turned):")
        for r0, r, k in moved:
            print(f"- {r0.shape_id}: {90 * k} deg, {r0.n_correct} -> {r.n_correct} of {r0.n_parts}")


if __name__ == "__main__":
    main()
