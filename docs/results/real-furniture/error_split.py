"""Which half of the pose fails: a model's rotations or its translations.

    python docs/results/real-furniture/error_split.py CHECKPOINT DATASET [--split test] [--order diagonal]

Scores three predictions of the model with the benchmark protocol of ``spaformer evaluate``
(matching within groups, part chamfer < 0.01): its own poses; its rotations with the ground-truth
translations ("rotation right"); the ground-truth rotations with its translations ("translation
right"). A part counted in both hybrids but not in the model's own row fails only because of the
combination. Prints one Markdown row per prediction (PA overall and per category), then how far
the model's part positions spread compared with the ground truth's
(:func:`spaformer.scoring.metrics.translation_spread`, median and quartiles over the shapes).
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
from spaformer.scoring.metrics import translation_spread


def hybrid(predict: Callable[[AssemblyBatch], Tensor], keep: str) -> Callable[[AssemblyBatch], Tensor]:
    """The model's poses (T, 7) ``[t, q]`` with the translation (``keep="rotation"``) or the rotation
    (``keep="translation"``) replaced by the ground truth of the same slot."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).detach().to("cpu", torch.float32)
        gt = batch.poses.detach().to("cpu", torch.float32)
        return torch.cat([gt[:, :3], pred[:, 3:]] if keep == "rotation" else [pred[:, :3], gt[:, 3:]], dim=1)

    return run


def recording_spread(predict: Callable[[AssemblyBatch], Tensor], spreads: list[Tensor]) -> Callable:
    """``predict``, appending each shape's :func:`translation_spread` (4,) to ``spreads``."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch)
        for s in batch.shape_slices:
            spreads.append(translation_spread(pred[s, :3].detach().float().cpu(), batch.poses[s, :3].float().cpu()))
        return pred

    return run


def main() -> None:
    ap = checkpoint_parser(__doc__)
    args = ap.parse_args()
    setup = checkpoint_evaluation(args.checkpoint, args.order)
    store, predict = open_dataset(args.dataset), setup.predict
    spreads: list[Tensor] = []
    rows = {"model": recording_spread(predict, spreads), "rotation right (GT translation)": hybrid(predict, "rotation"),
            "translation right (GT rotation)": hybrid(predict, "translation")}
    summaries = {name: evaluate_dataset(p, store, args.split, setup.order, progress=False,
                                        inputs=setup.inputs).summary for name, p in rows.items()}
    cats = sorted(next(iter(summaries.values()))["per_category"])
    print("| poses | PA % | " + " | ".join(cats) + " |")
    print("|---|---:|" + "---:|" * len(cats))
    for name, s in summaries.items():
        per = s["per_category"]
        print(f"| {name} | {s['overall']['PA']:.2f} | " + " | ".join(f"{per[c]['PA']:.1f}" for c in cats) + " |")
    table = torch.stack(spreads)
    q = [torch.nanquantile(table[:, k], torch.tensor([0.25, 0.5, 0.75])).tolist() for k in range(4)]
    print(f"\nspread of the model's part positions / the ground truth's ({len(spreads)} shapes, median "
          f"(quartiles)): {q[0][1]:.3f} ({q[0][0]:.3f}-{q[0][2]:.3f}); x {q[1][1]:.3f}, y (up) {q[2][1]:.3f}, "
          f"z {q[3][1]:.3f}")


if __name__ == "__main__":
    main()
