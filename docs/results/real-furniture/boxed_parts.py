"""A copy of a packed dataset with every part replaced by its canonical box: is part detail the gap?

    python docs/results/real-furniture/boxed_parts.py DATASET OUT [--seed 0]

Real parts are not boxes: rounded edges, holes, profiles, hardware. The synthetic parts mostly
are. This writes ``OUT``, a copy of ``DATASET`` (every file copied, nothing changed there) whose
``points.npy`` holds, for every part, as many points as before drawn uniformly (by area) on the
surface of the part's box in its canonical frame (the min-max box of its stored points). Poses,
groups, symmetry flags, contacts and splits stay as they were, so ``spaformer evaluate CHECKPOINT
OUT`` scores the model on the same objects built of plain boxes; a U-frame becomes a solid board,
so a model may lose a little there by the box alone. docs/results/real-furniture/README.md reports
what it gives on the real objects.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np


def box_surface_points(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """As many points as ``points`` (N, 3) drawn uniformly on the surface of their min-max box."""
    lo, hi = points.min(0), points.max(0)
    e = hi - lo
    face_areas = np.tile([e[1] * e[2], e[0] * e[2], e[0] * e[1]], 2) + 1e-12  # -x -y -z, +x +y +z
    n = len(points)
    face = rng.choice(6, size=n, p=face_areas / face_areas.sum())
    out = lo + rng.random((n, 3)) * e
    axis = face % 3
    out[np.arange(n), axis] = np.where(face < 3, lo[axis], hi[axis])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out}: exists; give a new directory")
    shutil.copytree(args.dataset, args.out)
    rng = np.random.default_rng(args.seed)
    points = np.load(args.dataset / "points.npy")
    boxed = np.stack([box_surface_points(p.astype(np.float64), rng) for p in points]).astype(np.float32)
    np.save(args.out / "points.npy", boxed)
    print(f"{args.out}: {len(points)} parts as boxes of {points.shape[1]} points")


if __name__ == "__main__":
    main()
