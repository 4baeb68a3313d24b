"""Model-free test-time fixes of a model's poses, scored by the protocol of ``spaformer evaluate``.

    python docs/results/real-furniture/post_process.py CHECKPOINT DATASET [--split val] [--order diagonal]
        [--samples 4,8] [--snap 0.01:0.004] [--spread 1.05,1.1,1.15] [--axis-snap 180,30]

Rows printed (Markdown, PA / CA / SR overall):

- ``model``: the checkpoint's own poses (as ``spaformer evaluate``);
- ``K subsets, part medoid``: the model run on K point subsets of every part (the evaluation's
  fixed subset and K-1 fresh random ones of the same size), and for every part the pose of the
  run whose posed points are closest, on average, to those of the other runs (a medoid: it keeps
  one run's rotation, so symmetric parts are not averaged into a wrong turn);
- ``K subsets, shape medoid``: the same, choosing one run for a whole shape (its parts' summed
  distances), so the parts of a shape stay from one assembly;
- ``snap G:D``: the model's poses with every part whose nearest point of the other parts is
  farther than ``G`` (normalised units) moved, in assembly order, straight towards that point
  until it is ``D`` away (one pass; rotations unchanged);
- ``spread xS``: the model's part positions moved S times as far from their shape's predicted
  centroid (rotations unchanged): predicted layouts are drawn together on the real objects
  (``error_split.py`` prints the spread), so a fixed factor is the simplest correction.

- ``axis snap <A``: every part whose predicted rotation is less than A degrees from one that maps
  the axes onto signed axes (the 24 turns of a cube) given that rotation (translations
  unchanged): furniture parts stand axis-aligned in their objects, so this tells whether the
  rotation errors are tilts (which it removes) or wrong choices among the aligned turns.

Then the share of parts farther than the first ``G`` from every other part of their shape, and of
parts within 5 degrees of an axis-aligned rotation, in the model's poses and in the ground truth's.

Nothing here is used by ``spaformer``; docs/results/real-furniture/README.md reports what the fixes
buy (judged on the synthetic validation splits, the real objects reported, not used).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch
from scipy.spatial import cKDTree
from script_args import checkpoint_parser
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.inputs import point_subset
from spaformer.data.store import open_dataset
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_evaluation
from spaformer.geometry.rotation import apply_pose, nearest_axis_aligned

EVERY_NTH_POINT = 4  # the posed points compared between runs and searched for gaps (speed only)


def subset_runs(predict: Callable[[AssemblyBatch], Tensor], batch: AssemblyBatch, samples: int,
                points: int, seed: int = 0) -> Tensor:
    """Poses (K, T, 7) of ``samples`` runs: the batch as given, then K-1 fresh random subsets of
    ``points`` of each part's stored points (``batch.points`` (T, N, 3)), drawn as the model's
    inputs are (:func:`spaformer.data.inputs.point_subset`)."""
    rng = np.random.default_rng(seed)
    runs = [predict(batch).float()]
    t, n, _ = batch.points.shape
    for _ in range(samples - 1):
        idx = torch.from_numpy(point_subset(t, n, points, rng))
        chosen = torch.gather(batch.points, 1, idx[..., None].expand(-1, -1, 3))
        runs.append(predict(dataclasses.replace(batch, input_points=chosen)).float())
    return torch.stack(runs)


def run_distances(runs: Tensor, points: Tensor) -> Tensor:
    """(K, T) summed mean squared distance of each run's posed part points (``points`` (T, n, 3))
    to those of every other run, point by point."""
    posed = torch.stack([apply_pose(r, points) for r in runs])  # (K, T, n, 3)
    return ((posed[:, None] - posed[None]) ** 2).sum(-1).mean(-1).sum(1)


def medoid(predict: Callable[[AssemblyBatch], Tensor], samples: int, points: int, per: str) -> Callable:
    """A predictor choosing among ``samples`` subset runs per part (``per="part"``) or per shape."""

    def run(batch: AssemblyBatch) -> Tensor:
        runs = subset_runs(predict, batch, samples, points)
        dist = run_distances(runs, batch.points[:, ::EVERY_NTH_POINT].float())
        if per == "part":
            return runs[dist.argmin(0), torch.arange(runs.shape[1])]
        out = runs[0].clone()
        for s in batch.shape_slices:
            out[s] = runs[int(dist[:, s].sum(1).argmin()), s]
        return out

    return run


def nearest_in_others(posed: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """For each point of part ``i`` of one posed shape (``posed`` (P, n, 3)): its distance (n,) to
    the nearest point of the shape's other parts, and that point (n, 3)."""
    others = np.concatenate([posed[j] for j in range(len(posed)) if j != i])
    dist, nearest = cKDTree(others).query(posed[i])
    return dist, others[nearest]


def nearest_gaps(poses: Tensor, points: Tensor) -> np.ndarray:
    """(P,) distance from each part of one shape, posed by ``poses`` (P, 7), to the nearest posed
    point of its other parts (``points`` (P, n, 3) canonical)."""
    posed = apply_pose(poses.float(), points.float()).numpy().astype(np.float64)
    return np.array([nearest_in_others(posed, i)[0].min() for i in range(len(posed))])


def floating(predict: Callable[[AssemblyBatch], Tensor], gap: float, counts: dict[str, list[int]]) -> Callable:
    """``predict`` unchanged, counting into ``counts`` (model / ground truth: [floating, parts])
    the parts farther than ``gap`` from every other part of their shape."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).float()
        pts = batch.points[:, ::EVERY_NTH_POINT]
        for s in batch.shape_slices:
            for name, poses in (("model", pred[s]), ("ground truth", batch.poses[s])):
                gaps = nearest_gaps(poses, pts[s])
                counts[name][0] += int((gaps > gap).sum())
                counts[name][1] += len(gaps)
        return pred

    return run


def snap(predict: Callable[[AssemblyBatch], Tensor], min_gap: float, keep: float) -> Callable:
    """A predictor moving floating parts towards their nearest neighbour (module docstring)."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).float().clone()
        pts = batch.points[:, ::EVERY_NTH_POINT].float()
        for s in batch.shape_slices:
            posed = apply_pose(pred[s], pts[s]).numpy().astype(np.float64)
            for i in range(len(posed)):  # in assembly order, each part against the others as moved so far
                dist, nearest = nearest_in_others(posed, i)
                k = int(dist.argmin())
                if dist[k] > min_gap:
                    step = (nearest[k] - posed[i][k]) * (1 - keep / dist[k])
                    posed[i] += step
                    pred[s.start + i, :3] += torch.from_numpy(step).float()
        return pred

    return run


def spread(predict: Callable[[AssemblyBatch], Tensor], factor: float) -> Callable:
    """A predictor moving every part ``factor`` times as far from its shape's predicted centroid."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).float().clone()
        for s in batch.shape_slices:
            t = pred[s, :3]
            centre = t.mean(0)
            pred[s, :3] = centre + factor * (t - centre)
        return pred

    return run


ALIGNED_DEGREES = 5.0  # a rotation this close to an axis-aligned one counts as aligned


def aligned(predict: Callable[[AssemblyBatch], Tensor], counts: dict[str, list[int]]) -> Callable:
    """``predict`` unchanged, counting into ``counts`` (model / ground truth: [aligned, parts]) the
    parts whose rotation is within ALIGNED_DEGREES of an axis-aligned one."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).float()
        for name, poses in (("model", pred), ("ground truth", batch.poses.float())):
            angle = torch.rad2deg(nearest_axis_aligned(poses[:, 3:])[1])
            counts[name][0] += int((angle < ALIGNED_DEGREES).sum())
            counts[name][1] += len(angle)
        return pred

    return run


def axis_snap(predict: Callable[[AssemblyBatch], Tensor], max_degrees: float) -> Callable:
    """A predictor turning every part within ``max_degrees`` of an axis-aligned rotation onto it."""

    def run(batch: AssemblyBatch) -> Tensor:
        pred = predict(batch).float().clone()
        nearest, angle = nearest_axis_aligned(pred[:, 3:])
        close = torch.rad2deg(angle) < max_degrees
        pred[close, 3:] = nearest[close]
        return pred

    return run


def shares(counts: dict[str, list[int]]) -> str:
    """``counts`` (name: [n, total]) as ``name P %, ...``, the percentages of n in total."""
    return ", ".join(f"{name} {100 * n / max(total, 1):.1f} %" for name, (n, total) in counts.items())


def main() -> None:
    ap = checkpoint_parser(__doc__, split="val")
    ap.add_argument("--samples", default="4,8", help="comma-separated K of the subset medoids")
    ap.add_argument("--snap", default="0.01:0.004", help="comma-separated GAP:DISTANCE of the snap rows")
    ap.add_argument("--spread", default="1.05,1.1,1.15", help="comma-separated factors S of the spread rows")
    ap.add_argument("--axis-snap", default="180,30",
                    help="comma-separated largest angles A (degrees) of the axis-snap rows")
    args = ap.parse_args()
    torch.set_num_threads(1)
    setup = checkpoint_evaluation(args.checkpoint, args.order)
    predict, order, inputs = setup.predict, setup.order, setup.inputs
    if inputs.points is None:
        raise SystemExit(f"{args.checkpoint}: its model reads every stored point; there are no subsets to draw")
    store = open_dataset(args.dataset)
    counts = {"model": [0, 0], "ground truth": [0, 0]}
    first_gap = float(args.snap.split(":")[0]) if args.snap else 0.01
    turns = {"model": [0, 0], "ground truth": [0, 0]}
    rows: dict[str, Callable] = {"model": floating(aligned(predict, turns), first_gap, counts)}
    for k in (int(v) for v in args.samples.split(",") if v):
        rows[f"{k} subsets, part medoid"] = medoid(predict, k, inputs.points, "part")
        rows[f"{k} subsets, shape medoid"] = medoid(predict, k, inputs.points, "shape")
    for spec in (v for v in args.snap.split(",") if v):
        gap, keep = (float(x) for x in spec.split(":"))
        rows[f"snap {spec}"] = snap(predict, gap, keep)
    for factor in (float(v) for v in args.spread.split(",") if v):
        rows[f"spread x{factor:g}"] = spread(predict, factor)
    for degrees in (float(v) for v in args.axis_snap.split(",") if v):
        rows[f"axis snap <{degrees:g}"] = axis_snap(predict, degrees)
    print(f"{args.dataset} --split {args.split} --order {args.order}\n")
    print("| poses | PA % | CA % | SR % |\n|---|---:|---:|---:|")
    for name, p in rows.items():
        o = evaluate_dataset(p, store, args.split, order, progress=False, inputs=inputs).summary["overall"]
        print(f"| {name} | {o['PA']:.2f} | {o['CA']:.2f} | {o['SR']:.2f} |", flush=True)
    print(f"\nparts farther than {first_gap} from every other part of their shape ({counts['model'][1]} parts): "
          + shares(counts))
    print(f"parts within {ALIGNED_DEGREES:g} degrees of an axis-aligned rotation: " + shares(turns))


if __name__ == "__main__":
    main()
