"""Geometric groups, reflection flags and contacts of a shape's parts (DESIGN section 2).

All functions work on the normalised shape (largest part extent 1) and are pure: arrays in,
arrays out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from spaformer.geometry.kdtree import build_tree, kdtree_threads, nearest_sq_distances, query_tree

GROUP_TOLERANCE = 0.1
SYM_TOLERANCE = 1.0  # multiples of the sampling floor (see reflection_flags)
CONTACT_THRESHOLD = 1e-3


def renumber_first_appearance(ids: np.ndarray) -> np.ndarray:
    """Relabel ids 0..M-1 in order of first appearance: [5, 2, 5, 7] -> [0, 1, 0, 2]."""
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.reshape(-1)]


def geometric_groups(
    extents: np.ndarray, labels: Sequence[str] | None = None, tolerance: float = GROUP_TOLERANCE
) -> np.ndarray:
    """Group ids (P,) int32, numbered 0..M-1 by first appearance, singletons included.

    extents: (P, 3) sorted box extents of the parts. Part ``i`` joins the first group whose first
    member ``r`` has ``|e_i - e_r| < tolerance * (|e_i| + |e_r|) / 2`` and, when ``labels`` are
    given, the same label; otherwise it starts a new group.
    """
    ext = np.asarray(extents, dtype=np.float64)
    norms = np.linalg.norm(ext, axis=1)
    reps: list[int] = []
    ids = np.empty(len(ext), dtype=np.int32)
    for i in range(len(ext)):
        for gid, r in enumerate(reps):
            same_label = labels is None or labels[i] == labels[r]
            close = np.linalg.norm(ext[i] - ext[r]) < tolerance * (norms[i] + norms[r]) / 2
            if same_label and close:
                ids[i] = gid
                break
        else:
            ids[i] = len(reps)
            reps.append(i)
    return ids


def _floor(tree, pts: np.ndarray) -> float:
    """Mean squared distance from each point of ``pts`` (N, 3), N >= 2, to its nearest other point
    (``tree``: the KD-tree of ``pts``; duplicated points count as distance 0)."""
    return float(np.mean(nearest_sq_distances(tree, pts, k=2)[:, 1]))


def sampling_floor(canonical_points: np.ndarray) -> np.ndarray:
    """Mean squared distance from each point to its nearest other point, per part: (P, N, 3) -> (P,).

    The chamfer distance of two samplings of the same surface is of this size, so it is the scale
    below which a part and a transformed copy of it cannot be told apart.
    """
    out = np.zeros(len(canonical_points))
    with kdtree_threads(1):
        for i, pts in enumerate(np.asarray(canonical_points, dtype=np.float64)):
            if len(pts) >= 2:
                out[i] = _floor(build_tree(pts), pts)
    return out


def reflection_flags(canonical_points: np.ndarray, tolerance: float = SYM_TOLERANCE) -> np.ndarray:
    """Per-axis mirror symmetry flags (P, 3) bool of parts in their canonical frames.

    canonical_points: (P, N, 3) centred at the box centre. Axis ``a`` of part ``i`` is flagged when
    ``CD(p, p reflected across the plane x_a = 0) < tolerance * sampling_floor(p)``: the mirror
    copy lies as close to the part as two samplings of one surface do. Measured on sampled boxes,
    cylinders, cones, L-shapes and half rings at 64, 256 and 1000 points per part, mirror-symmetric
    axes give 0.46-0.78 times the floor and asymmetric ones 1.04-65 times, so tolerance 1 separates
    them at every density. (A rule relative to the box size instead flags most L-shapes as
    symmetric along every axis.)

    One KD-tree per part serves the floor and all three mirrors: a reflection M is an isometry, so
    ``|p_i - M p_j| = |M p_i - p_j|`` and the mirror copy's points can query the part's own tree;
    both chamfer directions hold the same nearest distances, so one direction counted twice is
    the chamfer distance.
    """
    pts_all = np.asarray(canonical_points, dtype=np.float64)
    flags = np.zeros((len(pts_all), 3), dtype=bool)
    with kdtree_threads(1):
        for i, pts in enumerate(pts_all):
            tree = build_tree(pts)
            floor = _floor(tree, pts) if len(pts) >= 2 else 0.0
            for axis in range(3):
                mirrored = pts.copy()
                mirrored[:, axis] *= -1
                cd = 2.0 * float(np.mean(query_tree(tree, mirrored)[0]))
                flags[i, axis] = cd < tolerance * floor + 1e-12
    return flags


def find_contacts(
    assembled_points: np.ndarray, threshold: float = CONTACT_THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    """Ordered contact pairs of parts whose assembled clouds come within squared distance ``threshold``.

    assembled_points: (P, N, 3). For each unordered pair (i, j) in contact, the closest pair of
    points (a of i, b of j) gives two rows: (i, j) with a, and (j, i) with b.
    Returns ``pairs`` (K, 2) int64 sorted by (i, j) and ``point_index`` (K,) int64: the index in
    part i's cloud of its contact point (the same index addresses its canonical point).
    """
    pts = np.asarray(assembled_points, dtype=np.float64)
    p = pts.shape[0]
    ii, jj = np.triu_indices(p, k=1)
    # Only pairs whose bounding boxes come within the threshold can touch (the points' distance is
    # at least the boxes' gap, also in floating point), so the others are skipped.
    lo, hi = pts.min(axis=1), pts.max(axis=1)
    gap = np.maximum(0.0, np.maximum(lo[jj] - hi[ii], lo[ii] - hi[jj]))
    near = np.square(gap).sum(axis=1) < threshold
    # Points with no neighbour within the threshold (most of them) end their search early (-1).
    bound = float(np.sqrt(threshold)) * (1 + 1e-6)
    trees: dict[int, object] = {}  # one KD-tree per part, shared by all its pairs
    rows = []
    with kdtree_threads(1):
        for i, j in zip(ii[near], jj[near], strict=True):
            if j not in trees:
                trees[j] = build_tree(pts[j])
            nn = query_tree(trees[j], pts[i], bound)[1]
            found = nn >= 0
            dist = np.full(len(nn), math.inf)
            dist[found] = np.square(pts[i][found] - pts[j][nn[found]]).sum(-1)
            a = int(np.argmin(dist))  # the first of the closest points
            if dist[a] < threshold:
                rows.append((int(i), int(j), a))
                rows.append((int(j), int(i), int(nn[a])))
    if not rows:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    rows.sort()
    arr = np.asarray(rows, dtype=np.int64)
    return arr[:, :2], arr[:, 2]


def contact_rows(
    canonical_points: np.ndarray, assembled_points: np.ndarray, threshold: float = CONTACT_THRESHOLD
) -> np.ndarray:
    """The stored contacts (K, 5) float32 ``[i, j, x, y, z]`` of a shape: the pairs of
    :func:`find_contacts` on the assembled parts (P, N, 3), each with its point of part i in i's
    canonical frame (the same index into ``canonical_points`` (P, N, 3))."""
    pairs, point_idx = find_contacts(assembled_points, threshold)
    pts = np.asarray(canonical_points)[pairs[:, 0], point_idx] if len(pairs) else np.zeros((0, 3))
    return np.concatenate([pairs.astype(np.float32), np.asarray(pts, np.float32)], axis=1).reshape(-1, 5)



def group_consensus_flags(sym: np.ndarray, geo_ids: np.ndarray) -> np.ndarray:
    """Reflection flags (P, 3) bool made equal within every geometric group, by majority per axis.

    Two samplings of the same part can land on either side of the symmetry test's tolerance, so
    the legs of one chair could disagree; equivalent parts must not. An axis is set for a group
    when more than half its members have it set (a tie clears it: CA then tries fewer mirror
    copies, never more). Singletons keep their own flags.
    """
    flags = np.asarray(sym, dtype=bool)
    ids = np.asarray(geo_ids)
    out = flags.copy()
    for gid in np.unique(ids):
        members = ids == gid
        if members.sum() > 1:
            out[members] = flags[members].sum(axis=0) * 2 > members.sum()
    return out
