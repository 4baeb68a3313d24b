"""Which way the assembled objects of a dataset face: how many are deeper (z) than wide (x).

    python docs/results/real-furniture/facing.py DATASET[:SPLIT]...
    python docs/results/real-furniture/facing.py DATASET --metrics EVAL/metrics.json
    python docs/results/real-furniture/facing.py DATASET --turn-deeper OUT

Per dataset (a split when given, else every shape) and category: the number of shapes, how many
of them extend farther along z than along x in their ground-truth assembly (y is up), the
median x, y, z extents (normalised shape units), how tall the shapes are for their larger
horizontal side, how shallow for their width, and how many are square in plan (x and z
extents within 1 %). A model can only learn the facing convention of
its training sets; ``yaw_turns.py`` measures what a test set with another one costs.

``--metrics``: the PA of a ``spaformer evaluate`` report on DATASET (its ``metrics.json``) over
the shapes deeper than wide and over the others. ``--turn-deeper OUT``: a copy of DATASET, written
to OUT, with every shape deeper than wide turned a quarter about the vertical (poses only, so
the model's input is the same; ``evaluate`` on it asks what those shapes score in the other
facing).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from yaw_turns import quarter_turn_about_vertical

from spaformer.data.store import open_dataset, write_dataset
from spaformer.geometry.rotation import turn_assembly


def shape_extents(assembly) -> np.ndarray:
    """Extents (3,) along x, y, z of one record's GT-assembled points."""
    pts = assembly.assembled_points().reshape(-1, 3)
    return pts.max(0) - pts.min(0)


def deeper_than_wide(ext: np.ndarray) -> np.ndarray:
    """Whether shapes with extents (..., 3) extend farther along z than along x: (...,) bool."""
    return ext[..., 2] > ext[..., 0]


def square_in_plan(ext: np.ndarray, tolerance: float = 0.01) -> int:
    """How many of the (S, 3) extents have x and z within ``tolerance`` of the larger of the two."""
    return int((np.abs(ext[:, 2] - ext[:, 0]) < tolerance * ext[:, [0, 2]].max(axis=1)).sum())


def extents(dataset: str, split: str | None) -> dict[str, np.ndarray]:
    """Category -> (S, 3) extents along x, y, z of each shape's GT-assembled points."""
    store = open_dataset(dataset)
    indices = store.split(split) if split else range(len(store))
    out: dict[str, list[np.ndarray]] = defaultdict(list)
    for i in indices:
        a = store[int(i)]
        out[a.category].append(shape_extents(a))
    return {c: np.stack(v) for c, v in sorted(out.items())}


def print_counts(arg: str) -> None:
    dataset, _, split = arg.partition(":")
    print(f"\n{arg}\n\n| category | shapes | deeper than wide | median x / y / z | height / larger "
          f"horizontal side: 5th pct / median / 95th pct / max | depth / width: 5th pct | square in plan |\n"
          f"|---|---:|---:|---|---|---:|---:|")
    for category, ext in extents(dataset, split or None).items():
        deeper = int(deeper_than_wide(ext).sum())
        med = np.median(ext, 0)
        tall = ext[:, 1] / ext[:, [0, 2]].max(axis=1)
        q = np.quantile(tall, [0.05, 0.5, 0.95])
        print(f"| {category} | {len(ext)} | {deeper} ({100 * deeper / len(ext):.0f} %) | "
              f"{med[0]:.2f} / {med[1]:.2f} / {med[2]:.2f} | {q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} / "
              f"{tall.max():.2f} | {np.quantile(ext[:, 2] / ext[:, 0], 0.05):.2f} | {square_in_plan(ext)} |")


def print_pa_by_facing(dataset: str, metrics: str) -> None:
    """PA (micro over parts) of the report's shapes, deeper than wide or not."""
    store = open_dataset(dataset)
    counts = {True: [0, 0, 0], False: [0, 0, 0]}  # shapes, parts, correct parts
    for shape in json.loads(Path(metrics).read_text())["shapes"]:
        key = bool(deeper_than_wide(shape_extents(store[store.index_of(shape["shape_id"])])))
        counts[key][0] += 1
        counts[key][1] += shape["n_parts"]
        counts[key][2] += shape["n_correct"]
    print(f"\n{metrics}\n\n| shapes | count | parts | PA % |\n|---|---:|---:|---:|")
    for key, name in ((True, "deeper than wide"), (False, "the others")):
        s, p, c = counts[key]
        print(f"| {name} | {s} | {p} | {100 * c / max(p, 1):.2f} |")


def write_turned_copy(dataset: str, out: str) -> None:
    """DATASET with every shape deeper than wide turned +90 degrees about y through the origin."""
    store = open_dataset(dataset)
    turn = quarter_turn_about_vertical(1).double()
    records, turned = [], []
    for i in range(len(store)):
        a = store[i]
        if deeper_than_wide(shape_extents(a)):
            poses = turn_assembly(torch.from_numpy(a.poses).double(), turn, torch.zeros(3, dtype=torch.float64))
            a = dataclasses.replace(a, poses=poses.float().numpy())
            turned.append(a.shape_id)
        records.append(a)
    splits = {name: [store.shape_ids[j] for j in store.split(name)] for name in store.split_names()}
    source = dict(store.meta.get("source") or {}, turned_deeper_than_wide=turned)
    write_dataset(out, records, splits, source=source)
    print(f"wrote {out}: {len(turned)} of {len(store)} shapes turned ({', '.join(turned)})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", help="DATASET[:SPLIT]")
    parser.add_argument("--metrics", help="a spaformer evaluate metrics.json on the (first) dataset")
    parser.add_argument("--turn-deeper", metavar="OUT", help="write the turned copy of the (first) dataset here")
    args = parser.parse_args()
    if args.metrics:
        print_pa_by_facing(args.datasets[0].partition(":")[0], args.metrics)
    elif args.turn_deeper:
        write_turned_copy(args.datasets[0].partition(":")[0], args.turn_deeper)
    else:
        for arg in args.datasets:
            print_counts(arg)


if __name__ == "__main__":
    main()
