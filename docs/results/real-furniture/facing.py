"""Which way the assembled objects of a dataset face: how many are deeper (z) than wide (x).

    python docs/results/real-furniture/facing.py DATASET[:SPLIT]...

Per dataset (a split when given, else every shape) and category: the number of shapes, how many
of them extend farther along z than along x in their ground-truth assembly (y is up), and the
median x, y, z extents (normalised shape units). A model can only learn the facing convention of
its training sets; ``yaw_turns.py`` measures what a test set with another one costs.
"""

from __future__ import annotations

import sys
from collections import defaultdict

import numpy as np

from spaformer.data.store import open_dataset


def extents(dataset: str, split: str | None) -> dict[str, np.ndarray]:
    """Category -> (S, 3) extents along x, y, z of each shape's GT-assembled points."""
    store = open_dataset(dataset)
    indices = store.split(split) if split else range(len(store))
    out: dict[str, list[np.ndarray]] = defaultdict(list)
    for i in indices:
        a = store[int(i)]
        pts = a.assembled_points().reshape(-1, 3)
        out[a.category].append(pts.max(0) - pts.min(0))
    return {c: np.stack(v) for c, v in sorted(out.items())}


def main(argv: list[str]) -> None:
    if not argv:
        raise SystemExit(__doc__)
    for arg in argv:
        dataset, _, split = arg.partition(":")
        print(f"\n{arg}\n\n| category | shapes | deeper than wide | median x / y / z |\n|---|---:|---:|---|")
        for category, ext in extents(dataset, split or None).items():
            deeper = int((ext[:, 2] > ext[:, 0]).sum())
            med = np.median(ext, 0)
            print(f"| {category} | {len(ext)} | {deeper} ({100 * deeper / len(ext):.0f} %) | "
                  f"{med[0]:.2f} / {med[1]:.2f} / {med[2]:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
