"""Part merging: fuse touching parts of a shape into one part (a training augmentation).

Real flat-pack furniture comes in fused parts (a back frame with the rear legs, two panels into an
L, a seat with its apron), while the synthetic generator and PartNet's finest level split them.
:func:`merge_touching_parts` fuses random connected sets of touching parts (the record's contacts)
and rebuilds the shape with :func:`~spaformer.data.record.build_assembly`, the function every
importer uses, so canonical frames, the scale rule, groups, reflection flags and contacts of the
merged shape are computed exactly as if its parts had come from files.

Frames: the input record's parts are posed by their GT poses into its normalised frame; the
merged record is normalised again (its largest part is 1 long), so a merged-record point ``x``
lies at ``x / scale + center`` of the input record's normalised frame (:func:`merged_to_source`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spaformer.data.groups import renumber_first_appearance
from spaformer.data.record import Assembly, BuildConfig, build_assembly


@dataclass(frozen=True)
class MergeConfig:
    """probability: chance that a training shape gets touching parts fused (0: never);
    max_members: most original parts in one fused part."""

    probability: float = 0.0
    max_members: int = 3

    def __post_init__(self) -> None:
        if not 0 <= self.probability <= 1:
            raise ValueError(f"merge probability must be in [0, 1], got {self.probability!r}")
        if self.max_members < 2:
            raise ValueError(f"max_members must be >= 2 (a fused part has two parts or more), got "
                             f"{self.max_members!r}")


NO_MERGE = MergeConfig()  # the default: no part merging


def touching_pairs(a: Assembly) -> np.ndarray:
    """Unordered contact pairs (K, 2) int64 ``i < j`` of a record, sorted."""
    if len(a.contacts) == 0:
        return np.zeros((0, 2), np.int64)
    ij = np.sort(a.contacts[:, :2].astype(np.int64), axis=1)
    ij = ij[ij[:, 0] != ij[:, 1]]
    return np.unique(ij, axis=0)


def choose_fusions(
    num_parts: int, pairs: np.ndarray, rng: np.random.Generator, max_members: int = 3
) -> np.ndarray:
    """The fused part (P,) int64 of every original part, numbered 0..Q-1 by first member.

    Draws a number of fusions ``m`` uniformly in ``[1, max(1, P // 3)]`` and walks the touching
    ``pairs`` in random order, joining the two sides' fused parts when they are different and
    together have at most ``max_members`` parts, until ``m`` joins are made; at least two parts
    always remain. With no pair to join, every part stays its own (the identity).
    """
    parent = np.arange(num_parts)
    size = np.ones(num_parts, dtype=np.int64)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    target = int(rng.integers(1, max(1, num_parts // 3) + 1))
    joins, remaining = 0, num_parts
    for k in rng.permutation(len(pairs)):
        if joins >= target or remaining <= 2:
            break
        ri, rj = root(int(pairs[k, 0])), root(int(pairs[k, 1]))
        if ri == rj or size[ri] + size[rj] > max_members:
            continue
        parent[rj] = ri
        size[ri] += size[rj]
        joins += 1
        remaining -= 1
    return renumber_first_appearance(np.array([root(i) for i in range(num_parts)]))


def merge_parts(a: Assembly, fused: np.ndarray) -> Assembly:
    """The record of ``a`` with original part i fused into part ``fused[i]`` (P,) (Q parts).

    Each fused part is the union of its members' assembled points, resampled to the record's
    points per part; labels (and part names) of a fused part are its members' joined by ``+`` in
    sorted order, so equal fusions can group together. The stored order is dropped (it names the
    original parts). Returns ``a`` itself when nothing is fused.
    """
    fused = np.asarray(fused, dtype=np.int64)
    q = int(fused.max()) + 1
    if q == a.num_parts:
        return a
    world = a.assembled_points()
    members = [np.flatnonzero(fused == k) for k in range(q)]
    clouds = [world[m].reshape(-1, 3) for m in members]
    labels = ["+".join(sorted(a.sem_labels[i] for i in m)) if any(a.sem_labels[i] for i in m) else ""
              for m in members]
    names = None
    if a.part_names is not None:
        names = ["+".join(a.part_names[i] for i in m) for m in members]
    config = BuildConfig(n_points=a.num_points, max_parts=max(a.num_parts, 1))
    return build_assembly(clouds, shape_id=a.shape_id, category=a.category,
                          sem_labels=labels if any(labels) else None, part_names=names, config=config)


def merge_touching_parts(a: Assembly, rng: np.random.Generator, max_members: int = 3) -> Assembly:
    """``a`` with random connected sets of touching parts fused (:func:`choose_fusions`)."""
    if a.num_parts < 3:
        return a
    return merge_parts(a, choose_fusions(a.num_parts, touching_pairs(a), rng, max_members))


def merged_to_source(merged: Assembly, points: np.ndarray) -> np.ndarray:
    """Points (..., 3) of the merged record's normalised frame -> the source record's normalised frame."""
    return np.asarray(points, dtype=np.float64) / merged.scale + np.asarray(merged.center, np.float64)
