"""Which half of the pose fails: a model's rotations or its translations.

    python docs/results/real-furniture/error_split.py CHECKPOINT DATASET [--split test] [--order diagonal]

Scores three predictions of the model with the benchmark protocol of ``spaformer evaluate``
(matching within groups, part chamfer < 0.01): its own poses; its rotations with the ground-truth
translations ("rotation right"); the ground-truth rotations with its translations ("translation
right"). A part counted in both hybrids but not in the model's own row fails only because of the
combination. Prints one Markdown row per prediction (PA overall and per category).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import torch
from torch import Tensor

from spaformer.cli.options import DEFAULT_ORDER
from spaformer.data.batch import AssemblyBatch
from spaformer.data.inputs import InputConfig
from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_predictor
from spaformer.engine.ordering import evaluation_order


def hybrid(predict: Callable[[AssemblyBatch], Tensor], keep: str) -> Callable[[AssemblyBatch], Tensor]:
    """The model's poses (T, 7) ``[t, q]`` with the translation (``keep="rotation"``) or the rotation
    (``keep="translation"``) replaced by the ground truth of the same slot."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).detach().to("cpu", torch.float32)
        gt = batch.poses.detach().to("cpu", torch.float32)
        return torch.cat([gt[:, :3], pred[:, 3:]] if keep == "rotation" else [pred[:, :3], gt[:, 3:]], dim=1)

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("dataset")
    ap.add_argument("--split", default="test")
    ap.add_argument("--order", default="diagonal", help="an evaluate --order mode (default: diagonal)")
    args = ap.parse_args()
    predict, info = checkpoint_predictor(args.checkpoint, "cpu")
    store = open_dataset(args.dataset)
    predict, order, _ = evaluation_order(predict, args.order, None, pattern=info.get("order") or DEFAULT_ORDER,
                                         checkpoint=info.get("checkpoint"))
    rows = {"model": predict, "rotation right (GT translation)": hybrid(predict, "rotation"),
            "translation right (GT rotation)": hybrid(predict, "translation")}
    summaries = {name: evaluate_dataset(p, store, args.split, order, progress=False,
                                        inputs=InputConfig(**info["inputs"])).summary for name, p in rows.items()}
    cats = sorted(next(iter(summaries.values()))["per_category"])
    print("| poses | PA % | " + " | ".join(cats) + " |")
    print("|---|---:|" + "---:|" * len(cats))
    for name, s in summaries.items():
        per = s["per_category"]
        print(f"| {name} | {s['overall']['PA']:.2f} | " + " | ".join(f"{per[c]['PA']:.1f}" for c in cats) + " |")


if __name__ == "__main__":
    main()
