"""An up classifier for whole assembled shapes: can it find up, and does it mend tipped assemblies?

    python docs/results/real-furniture/upright_check.py train OUT.pt [--steps 3000] [--threads 2]
    python docs/results/real-furniture/upright_check.py apply OUT.pt CHECKPOINT DATASET:SPLIT ...
    python docs/results/real-furniture/upright_check.py categories OUT.pt DATASET:SPLIT ...

``upright.py`` found assemblies built right but lying on a side (a tall cabinet laid down).
``train`` fits an *up classifier*: a PointNet (widths 64-128-256, the pose model's part encoder)
over 1,024 points of a whole assembled shape, which says which of the six signed axes is the
true up (+y, DESIGN section 4). Its training shapes are the ground-truth assemblies of the train
splits of ``--train`` (6,000 shapes of each by default), each batch turned by random cube turns
(:func:`spaformer.geometry.rotation.axis_aligned_rotations`, 4 per up direction) with 0.01
jitter; batch 64, Adam 1e-3. Every 500 steps it prints the accuracy on 1,000 shapes of each
validation split, turned by fixed random cube turns, and on the real objects (reported only),
and at the end per category of the real objects.

``categories`` prints, per category of each DATASET:SPLIT, for how many GT assemblies (turned as
in ``train``'s validation) the classifier finds the up.

``apply`` scores CHECKPOINT as ``spaformer evaluate`` does (ground-truth ``diagonal`` order) on
each DATASET:SPLIT, as it is and with every predicted assembly whose up the classifier puts on
another axis, with a probability above a threshold, turned upright (the smallest cube turn that
takes that axis to +y, about the predicted centroid; 180 degrees about x for -y). The classifier
sees the model's input points in the predicted poses, nothing of the ground truth. The threshold
is to be chosen on a validation split; the real objects are a test set.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import Tensor, nn
from upright import once_per_batch

from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.geometry.rotation import (
    apply_pose,
    axis_aligned_rotations,
    matrix_to_quat,
    quat_canonical,
    quat_to_matrix,
    turn_assembly,
)
from spaformer.models.pointnet import PointNetEncoder
from spaformer.scoring.metrics import aggregate

CLOUD_POINTS = 1024
TRAIN_SETS = ("data/synthetic-full", "data/synthetic-flatpack-10k", "data/shapeassembly")
REAL = "data/furniture"
THRESHOLDS = (0.5, 0.7, 0.9, 0.97)
TURNS = quat_to_matrix(axis_aligned_rotations(torch.float32))  # (24, 3, 3)
AXES = torch.tensor([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=torch.float32)
UP = 2  # the row of AXES that is +y
UP_AFTER_TURN = torch.stack([(AXES @ (m @ AXES[UP])).argmax() for m in TURNS])  # (24,): where a turn puts +y


def assembled_cloud(points: Tensor, poses: Tensor, rng: np.random.Generator) -> Tensor:
    """(P, N, 3) canonical part points and (P, 7) poses -> (CLOUD_POINTS, 3): points of the posed
    parts, each part drawn in proportion to its box's area, centred on the cloud's box and scaled so
    that its longest side spans [-1, 1]."""
    extent = (points.amax(1) - points.amin(1)).double().numpy()
    area = extent[:, 0] * extent[:, 1] + extent[:, 1] * extent[:, 2] + extent[:, 0] * extent[:, 2] + 1e-6
    posed = apply_pose(poses.float(), points.float())
    part = torch.from_numpy(rng.choice(len(area), CLOUD_POINTS, p=area / area.sum()))
    point = torch.from_numpy(rng.integers(0, points.shape[1], CLOUD_POINTS))
    x = posed[part, point]
    lo, hi = x.amin(0), x.amax(0)
    return (x - (lo + hi) / 2) / ((hi - lo).max() / 2 + 1e-9)


def ground_truth_clouds(root: str, split: str, cap: int, seed: int = 0) -> tuple[Tensor, list[str]]:
    """(S, CLOUD_POINTS, 3) clouds of up to ``cap`` (0: all) GT assemblies of a split, and their categories."""
    store = open_dataset(root)
    rng = np.random.default_rng(seed)
    ids = store.split(split)
    if cap and len(ids) > cap:
        ids = rng.choice(ids, cap, replace=False)
    shapes = [store[int(i)] for i in ids]
    return (torch.stack([assembled_cloud(torch.from_numpy(a.points), torch.from_numpy(a.poses), rng) for a in shapes]),
            [a.category for a in shapes])


class UpClassifier(nn.Module):
    """(B, CLOUD_POINTS, 3) -> (B, 6) logits of which row of AXES is the true up."""

    def __init__(self):
        super().__init__()
        self.encoder = PointNetEncoder((64, 128, 256), 256)
        self.out = nn.Linear(256, len(AXES))

    def forward(self, x: Tensor) -> Tensor:
        return self.out(self.encoder(x))


def turned(x: Tensor, turn: Tensor) -> Tensor:
    """Clouds (B, N, 3) each turned by the cube turn of index ``turn`` (B,)."""
    return torch.einsum("bij,bnj->bni", TURNS[turn], x)


def up_accuracy(model: UpClassifier, clouds: Tensor, seed: int = 1) -> Tensor:
    """(S,) bool: the classifier finds the up of each cloud turned by a fixed random cube turn."""
    turn = torch.randint(0, len(TURNS), (len(clouds),), generator=torch.Generator().manual_seed(seed))
    model.eval()
    with torch.no_grad():
        guess = torch.cat([model(turned(clouds[i:i + 256], turn[i:i + 256])).argmax(1)
                           for i in range(0, len(clouds), 256)])
    return guess == UP_AFTER_TURN[turn]


def train(args: argparse.Namespace) -> None:
    start = time.time()
    clouds = torch.cat([ground_truth_clouds(root, "train", args.shapes)[0] for root in args.train])
    print(f"{len(clouds)} training shapes ({time.time() - start:.0f} s)", flush=True)
    val = {root: ground_truth_clouds(root, "val", 1000)[0] for root in args.train}
    real, categories = ground_truth_clouds(REAL, "test", 0)
    torch.manual_seed(0)
    model = UpClassifier()
    optimizer = torch.optim.Adam(model.parameters(), 1e-3)
    for step in range(1, args.steps + 1):
        model.train()
        pick = torch.randint(0, len(clouds), (64,))
        turn = torch.randint(0, len(TURNS), (64,))
        x = turned(clouds[pick], turn) + 0.01 * torch.randn(64, CLOUD_POINTS, 3)
        loss = nn.functional.cross_entropy(model(x), UP_AFTER_TURN[turn])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % 500 == 0 or step == args.steps:
            accuracy = {root.split("/")[-1]: f"{100 * up_accuracy(model, c).float().mean():.1f}"
                        for root, c in val.items()}
            print(f"step {step}: loss {loss.item():.3f}, val up accuracy % {accuracy}, real objects (reported) "
                  f"{100 * up_accuracy(model, real).float().mean():.1f} ({time.time() - start:.0f} s)", flush=True)
    torch.save(model.state_dict(), args.out)
    print(f"real objects, up found per category: {per_category(up_accuracy(model, real), categories)}")


def per_category(right: Tensor, categories: list[str]) -> str:
    """'cat found/count, ...' from (S,) bool and the S shapes' categories."""
    return ", ".join(f"{c} {int(right[[i for i, k in enumerate(categories) if k == c]].sum())}/{categories.count(c)}"
                     for c in sorted(set(categories)))


def load_classifier(path: str) -> UpClassifier:
    model = UpClassifier()
    model.load_state_dict(torch.load(path, weights_only=True))
    return model.eval()


def categories(args: argparse.Namespace) -> None:
    model = load_classifier(args.classifier)
    for spec in args.datasets:
        root, _, split = spec.partition(":")
        clouds, names = ground_truth_clouds(root, split, 1000 if split != "test" else 0)
        right = up_accuracy(model, clouds)
        print(f"{spec}: up found for {100 * right.float().mean():.1f} %: {per_category(right, names)}", flush=True)


def upright_turn(axis: int) -> Tensor:
    """The canonical quaternion (4,) of the smallest cube turn that takes AXES[axis] to +y."""
    fits = [m for m in TURNS if torch.allclose(m @ AXES[axis], AXES[UP])]
    best = max(fits, key=lambda m: float(torch.trace(m)))  # the first of equals: 180 deg about x for -y
    return quat_canonical(matrix_to_quat(best[None]))[0]


def set_upright(predict, model: UpClassifier, threshold: float, turned_ids: list[str], up_probabilities: dict):
    """``predict`` (it returns a copy to change: :func:`upright.once_per_batch`) with each shape whose
    up the classifier puts off +y (probability > threshold) turned upright; the classifier's (6,)
    probabilities are kept per shape id in ``up_probabilities`` for the other thresholds."""

    def run(batch):
        pred = predict(batch)
        rng = np.random.default_rng(0)
        for shape_id, s in zip(batch.shape_ids, batch.shape_slices, strict=True):
            if shape_id not in up_probabilities:
                with torch.no_grad():
                    cloud = assembled_cloud(batch.input_points[s].cpu(), pred[s], rng)[None]
                    up_probabilities[shape_id] = model(cloud).softmax(1)[0]
            p = up_probabilities[shape_id]
            axis = int(p.argmax())
            if axis != UP and p[axis] > threshold:
                turned_ids.append(shape_id)
                pred[s] = turn_assembly(pred[s], upright_turn(axis), pred[s, :3].mean(0))
        return pred

    return run


def apply(args: argparse.Namespace) -> None:
    model = load_classifier(args.classifier)
    setup = checkpoint_evaluation(args.checkpoint, "diagonal")
    print("| dataset | model PA % | " + " | ".join(f"threshold {t}: PA % (turned)" for t in THRESHOLDS) + " |")
    print("|---|---:|" + "---:|" * len(THRESHOLDS))
    for spec in args.datasets:
        root, _, split = spec.partition(":")
        store = open_dataset(root)
        predict_once, up_probabilities = once_per_batch(setup.predict, {}), {}  # one model run for all rows
        as_is = evaluate_dataset(predict_once, store, split, setup.order, progress=False, inputs=setup.inputs)
        row = [spec, f"{aggregate(as_is.records)['overall']['PA']:.2f}"]
        for threshold in THRESHOLDS:
            ids: list[str] = []
            records = evaluate_dataset(set_upright(predict_once, model, threshold, ids, up_probabilities), store,
                                       split, setup.order, progress=False, inputs=setup.inputs).records
            row.append(f"{aggregate(records)['overall']['PA']:.2f} ({len(ids)})")
        print("| " + " | ".join(row) + " |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="fit the up classifier on GT assemblies")
    t.add_argument("out", help="where to write the classifier's state dict (.pt)")
    t.add_argument("--train", nargs="+", default=list(TRAIN_SETS),
                   help="packed datasets to train on (their train splits)")
    t.add_argument("--shapes", type=int, default=6000, help="training shapes drawn from each dataset")
    t.add_argument("--steps", type=int, default=3000)
    t.add_argument("--threads", type=int, default=2)
    a = sub.add_parser("apply", help="score a checkpoint with its assemblies set upright by the classifier")
    a.add_argument("classifier", help="a state dict written by train")
    a.add_argument("checkpoint", help="a checkpoint or run directory, or a shipped name such as general")
    a.add_argument("datasets", nargs="+", metavar="DATASET:SPLIT")
    a.add_argument("--threads", type=int, default=2)
    c = sub.add_parser("categories", help="how often the classifier finds the up of GT assemblies, per category")
    c.add_argument("classifier", help="a state dict written by train")
    c.add_argument("datasets", nargs="+", metavar="DATASET:SPLIT")
    c.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    {"train": train, "apply": apply, "categories": categories}[args.command](args)


if __name__ == "__main__":
    main()
