"""How tall storage furniture stands in each dataset: the spread of height over width.

    python docs/results/real-furniture/proportions.py DATASET:SPLIT ... [--categories C ...] [--most 2000]

For every shape of a listed category (by default the storage categories of the synthetic and
ShapeAssembly sets and of the real objects) in the split, the ground-truth assembly's extent along
the vertical (y, DESIGN section 4) over its larger horizontal extent (x or z); prints per dataset
the quantiles 10/25/50/75/90 %, the largest ratio and the share of shapes taller than 1.5 times their width, and
with ``--list`` every shape's ratio. Reads the ground truth only; no model.
"""

from __future__ import annotations

import argparse

import numpy as np

from spaformer.data.store import open_dataset

STORAGE = ("StorageFurniture", "bookcase", "cabinet", "shelf", "tvunit")
QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)


def height_over_width(points: np.ndarray) -> float:
    """(..., 3) assembled points -> y extent / max(x extent, z extent)."""
    extent = points.reshape(-1, 3).max(0) - points.reshape(-1, 3).min(0)
    return float(extent[1] / max(extent[0], extent[2]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", metavar="DATASET:SPLIT")
    parser.add_argument("--categories", nargs="+", default=list(STORAGE), help="categories to measure")
    parser.add_argument("--most", type=int, default=2000, help="shapes read per dataset at most (the first ones)")
    parser.add_argument("--list", action="store_true", help="also print every shape's ratio")
    args = parser.parse_args()
    quantiles = " | ".join(f"{int(q * 100)} %" for q in QUANTILES)
    print(f"| dataset | shapes | {quantiles} | largest | taller than 1.5 x wide |")
    print("|---|---:|" + "---:|" * (len(QUANTILES) + 2))
    for spec in args.datasets:
        root, _, split = spec.partition(":")
        store = open_dataset(root)
        ratios = {}
        for i in store.split(split or "test"):
            shape = store[int(i)]
            if shape.category in args.categories:
                ratios[shape.shape_id] = height_over_width(shape.assembled_points())
            if len(ratios) >= args.most:
                break
        if not ratios:
            raise SystemExit(f"{spec}: no shape of the categories {', '.join(args.categories)}")
        r = np.array(list(ratios.values()))
        print(f"| {spec} | {len(r)} | " + " | ".join(f"{v:.2f}" for v in np.quantile(r, QUANTILES))
              + f" | {r.max():.2f} | {100 * (r > 1.5).mean():.0f} % |")
        if args.list:
            for shape_id, ratio in ratios.items():
                print(f"  {shape_id}: {ratio:.2f}")


if __name__ == "__main__":
    main()
