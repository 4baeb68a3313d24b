"""How much of a model's loss is the whole assembly standing on the wrong side (tipped over).

    python docs/results/real-furniture/upright.py CHECKPOINT DATASET [--split test] [--order diagonal]

``yaw_turns.py`` asks which way an assembled object faces about the vertical; this asks which of
its sides it stands on. It scores the model's poses as ``spaformer evaluate`` does (same protocol,
order and inputs) 24 times: with the whole predicted assembly turned rigidly about its predicted
centroid by each rotation of a cube (the turns that map the axes onto signed axes,
:func:`spaformer.geometry.rotation.axis_aligned_rotations`). Per shape it keeps the turn whose
assembled shape is nearest the ground truth by shape chamfer distance (SCD, not by PA), and prints
PA / CA / SR / SCD of

- the model as it is;
- the nearest of the 4 turns about the vertical (y): the facing of ``yaw_turns.py``;
- the nearest of all 24: also tipping the object onto another side.

and the shapes for which a tipping turn (one that moves the vertical) is the nearest, with their
parts placed both ways: those are assemblies built right but lying on a side (a tall cabinet laid
down as a sideboard). A diagnostic: the nearest turn uses the ground truth, so its rows are no
score of a predictor. ``spaformer evaluate`` never turns anything.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from script_args import checkpoint_parser
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.geometry.rotation import axis_aligned_rotations, quat_to_matrix, turn_assembly
from spaformer.scoring.metrics import aggregate

UP = 1  # y is up in every dataset (DESIGN section 4)


def keeps_vertical(q: Tensor) -> bool:
    """True when the rotation ``q`` (4,) maps the vertical axis onto itself (a turn about it)."""
    return bool(quat_to_matrix(q)[UP, UP] > 0.5)


def once_per_batch(predict: Callable[[AssemblyBatch], Tensor], cache: dict) -> Callable[[AssemblyBatch], Tensor]:
    """``predict`` run once per batch (``cache``, keyed by the batch's dataset indices, may be shared
    by several wrappers); every call returns a float32 CPU copy of the cached poses to change."""

    def run(batch: AssemblyBatch) -> Tensor:
        key = tuple(batch.indices.tolist())
        if key not in cache:
            cache[key] = predict(batch).detach().to("cpu", torch.float32)
        return cache[key].clone()

    return run


def turned(predict: Callable[[AssemblyBatch], Tensor], q: Tensor, cache: dict) -> Callable[[AssemblyBatch], Tensor]:
    """``predict`` with every shape's whole assembly turned by ``q`` (4,) about the mean of its
    predicted translations; the model runs once per batch (``cache``) for all turns."""
    predict_once = once_per_batch(predict, cache)

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict_once(batch)
        for s in batch.shape_slices:
            pred[s] = turn_assembly(pred[s], q, pred[s, :3].mean(0))
        return pred

    return run


def main() -> None:
    args = checkpoint_parser(__doc__).parse_args()
    torch.set_num_threads(1)
    setup = checkpoint_evaluation(args.checkpoint, args.order)
    store = open_dataset(args.dataset)
    turns = axis_aligned_rotations(torch.float32)
    cache: dict = {}
    runs = [evaluate_dataset(turned(setup.predict, q, cache), store, args.split, setup.order, progress=False,
                             inputs=setup.inputs).records for q in turns]
    upright = [k for k, q in enumerate(turns) if keeps_vertical(q)]
    n = len(runs[0])
    nearest_yaw = [min(upright, key=lambda k: runs[k][i].scd) for i in range(n)]
    nearest_any = [min(range(len(turns)), key=lambda k: runs[k][i].scd) for i in range(n)]
    def picked(turn_of_shape: list[int]) -> dict:
        return aggregate([runs[k][i] for i, k in enumerate(turn_of_shape)])["overall"]

    rows = {
        "model": aggregate(runs[0])["overall"],
        "nearest turn about the vertical (by SCD)": picked(nearest_yaw),
        "nearest of the 24 cube turns (by SCD)": picked(nearest_any),
    }
    print(f"{args.dataset} --split {args.split}, order {args.order}: {n} shapes")
    print("\n| poses | PA % | CA % | SR % | SCD x1e3 |\n|---|---:|---:|---:|---:|")
    for name, s in rows.items():
        print(f"| {name} | {s['PA']:.2f} | {s['CA']:.2f} | {s['SR']:.2f} | {s['SCD']:.2f} |")
    tipped = [i for i, k in enumerate(nearest_any) if k not in upright]
    print(f"\nshapes whose nearest turn tips them: {len(tipped)} of {n}")
    for i in tipped:
        r0, r = runs[0][i], runs[nearest_any[i]][i]
        print(f"- {r0.shape_id}: {r0.n_correct} -> {r.n_correct} of {r0.n_parts}")


if __name__ == "__main__":
    main()
