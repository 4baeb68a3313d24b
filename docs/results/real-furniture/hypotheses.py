"""What the pose hypotheses of a model with ``model.hypotheses`` K > 1 place, one by one and at best.

    python docs/results/real-furniture/hypotheses.py CHECKPOINT DATASET [--split test] [--order diagonal]

Scores, by the protocol of ``spaformer evaluate`` (same order and inputs; a ground-truth order
pattern only), the model as it answers (each shape's most confident hypothesis), every hypothesis
k alone, per shape the most self-consistent hypothesis (parts in contact minus parts passing
through each other, :mod:`spaformer.scoring.consistency`, as ``--order-search`` chooses among
orders: no ground truth), and the hypothesis nearest the ground truth by shape chamfer (SCD; an oracle:
it reads the ground truth, so it is no score of a predictor, but it says how much a better choice
among the hypotheses could buy). Then how many shapes each hypothesis is the nearest for, and the
share of shapes where the confidence head chose that one. ``spaformer evaluate`` reports the first
row only.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from script_args import checkpoint_parser
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.store import open_dataset
from spaformer.engine.checkpoint import load_checkpoint
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.engine.weights import resolve_weights
from spaformer.models.pose_hypotheses import shape_logits
from spaformer.scoring.consistency import assembly_consistency
from spaformer.scoring.metrics import aggregate


def main() -> None:
    args = checkpoint_parser(__doc__).parse_args()
    torch.set_num_threads(1)
    setup = checkpoint_evaluation(args.checkpoint, args.order)
    if setup.ordered is not None:
        raise SystemExit(f"--order {args.order}: this script scores ground-truth order patterns only")
    model = load_checkpoint(resolve_weights(args.checkpoint)).build_model().eval()
    count = int(getattr(model.cfg, "hypotheses", 1))
    if count < 2:
        raise SystemExit(f"{args.checkpoint}: a model with one pose hypothesis")
    store = open_dataset(args.dataset)
    cache: dict[tuple[int, ...], Tensor] = {}
    chosen: dict[str, int] = {}
    consistent: dict[str, int] = {}

    def every(batch: AssemblyBatch) -> Tensor:
        key = tuple(batch.indices.tolist())
        if key not in cache:
            with torch.no_grad():
                cache[key] = model(batch, all_hypotheses=True).float()
            for s, sid in zip(batch.shape_slices, batch.shape_ids, strict=True):
                part = cache[key][s][None]  # (1, P, K, 8)
                chosen[sid] = int(shape_logits(part, torch.ones(part.shape[:2], dtype=torch.bool)).argmax())
                scores = [assembly_consistency(batch.points[s].float(), part[0, :, k, :7]).score
                          for k in range(count)]
                consistent[sid] = max(range(count), key=lambda k: scores[k])
        return cache[key]

    def hypothesis(k: int) -> Callable[[AssemblyBatch], Tensor]:
        return lambda batch: every(batch)[:, k, :7]

    runs = [evaluate_dataset(hypothesis(k), store, args.split, setup.order, progress=False,
                             inputs=setup.inputs).records for k in range(count)]
    answered = evaluate_dataset(setup.predict, store, args.split, setup.order, progress=False,
                                inputs=setup.inputs).records
    nearest = [min(range(count), key=lambda k: runs[k][i].scd) for i in range(len(answered))]
    rows = {"model (most confident hypothesis)": answered}
    rows |= {f"hypothesis {k} alone": runs[k] for k in range(count)}
    by_id = {r.shape_id: i for i, r in enumerate(answered)}
    rows["most self-consistent hypothesis per shape"] = [runs[consistent[sid]][i] for sid, i in by_id.items()]
    rows["nearest hypothesis per shape (by SCD, oracle)"] = [runs[k][i] for i, k in enumerate(nearest)]
    print(f"{args.dataset} --split {args.split}, order {args.order}: {len(answered)} shapes, {count} hypotheses")
    print("\n| poses | PA % | CA % | SR % | SCD x1e3 |\n|---|---:|---:|---:|---:|")
    for name, records in rows.items():
        s = aggregate(records)["overall"]
        print(f"| {name} | {s['PA']:.2f} | {s['CA']:.2f} | {s['SR']:.2f} | {s['SCD']:.2f} |")
    print("\nshapes each hypothesis is nearest for: "
          + ", ".join(f"{k}: {nearest.count(k)}" for k in range(count)))
    print("shapes each hypothesis was chosen for: "
          + ", ".join(f"{k}: {list(chosen.values()).count(k)}" for k in range(count)))
    hits = sum(chosen[r.shape_id] == k for r, k in zip(answered, nearest, strict=True))
    print(f"the chosen hypothesis is the nearest for {hits} of {len(answered)} shapes "
          f"({100 * hits / max(len(answered), 1):.1f} %)")


if __name__ == "__main__":
    main()
