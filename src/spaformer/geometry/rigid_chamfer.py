"""Chamfer distances between rigidly posed copies of canonical part clouds (the metrics' fast path).

Every cloud the metrics compare is a canonical part cloud ``p`` (N, 3) under a pose: the part
chamfer compares ``X = A(p)`` with ``Y = B(p)`` (predicted and GT pose of the same points), the
matching compares slot i's points under its predicted pose with the same points under the GT pose
of slot j, and the shape chamfer compares unions of such copies. Distances do not change under a
rigid motion, so with ``M = B^-1 A``::

    min_j |A p_i - B p_j| = min_j |M p_i - p_j|        min_i |B p_j - A p_i| = min_i |M^-1 p_j - p_i|

and one KD-tree over the canonical cloud ``p`` answers both directions of every comparison of its
copies, instead of one tree per posed cloud and direction. Each search is bounded by an exact upper
bound: ``p_i`` itself is in the cloud, so its copy's nearest neighbour is no farther than
``max_i |A p_i - B p_i|``, and the tree search prunes everything beyond it (the closer the poses,
the less it visits).

The shape chamfer of an assembly (:func:`assembled_chamfer`) starts from each point's distance to
its own part's copy (an upper bound of its distance to the whole other assembly) and searches only
the other parts whose bounding box is closer than that bound, in those parts' canonical trees.

All values equal those of :func:`spaformer.geometry.chamfer.chamfer_batched` /
:func:`~spaformer.geometry.chamfer.chamfer_packed` on the posed clouds up to rounding (the
squared distances are the search's own, measured in float64 in the canonical frame; tested to
1e-9 relative). No gradient (metrics and matching).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor

from spaformer.geometry.kdtree import build_tree, kdtree_threads, query_tree, search_in_threads
from spaformer.geometry.rotation import quat_to_matrix

# Slack on a search bound (relative, and absolute per unit of coordinate size), so that rounding
# in the float64 pose arithmetic never excludes the point that sets the bound.
_BOUND_SLACK = 1e-6
_ABS_SLACK = 1e-9


@dataclass(frozen=True)
class CopyDistances:
    """The result of :func:`rigid_copy_chamfer` for K pairs of copies of N-point clouds.

    chamfer: (K,) ``CD(X_k, Y_k)``; x_to_y: (K, N) squared distance of each point of ``X_k`` to the
    cloud ``Y_k``; y_to_x: (K, N) the reverse. float64, on the CPU.
    """

    chamfer: Tensor
    x_to_y: Tensor
    y_to_x: Tensor


def canonical_trees(points: Tensor, clouds: Sequence[int] | None = None) -> dict[int, KDTree]:
    """KD-trees over canonical clouds ``points`` (C, N, 3): one per cloud index in ``clouds`` (all)."""
    pts = points.detach().to("cpu", torch.float64).numpy()
    wanted = range(len(pts)) if clouds is None else sorted(set(int(c) for c in clouds))
    return {c: build_tree(pts[c]) for c in wanted}


def _pose_arrays(pose: Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices (K, 3, 3) and translations (K, 3), float64 numpy, of poses (K, 7) ``[t, q]``."""
    p = pose.detach().to("cpu", torch.float64)
    return quat_to_matrix(p[:, 3:]).numpy(), p[:, :3].numpy()


def _posed(points: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """Canonical points (K, N, 3) under poses (K, 3, 3), (K, 3): ``R p + t`` (world)."""
    return points @ rot.transpose(0, 2, 1) + trans[:, None]


def _to_frame(points: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """World points (m, 3) into the frame of one pose ``(rot, trans)``: ``R^T (x - t)``."""
    return (points - trans) @ rot


def _coordinate_scale(canon: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> float:
    """An upper bound of every world coordinate's size: the largest canonical coordinate plus the
    largest translation, for canonical clouds ``canon`` (C, N, 3) and translations (K, 3)."""
    return float(np.abs(canon).max() + max(np.abs(tx).max(), np.abs(ty).max()))


def _slack(bound: float, scale: float) -> float:
    """``bound`` widened by the rounding slack for coordinates of size ``scale``."""
    return bound * (1 + _BOUND_SLACK) + _ABS_SLACK * (1.0 + scale)


def _group_by(keys: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``(key, positions)`` of every distinct key of ``keys`` (K,), positions ascending."""
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    ends = np.r_[starts[1:], len(keys)]
    return [(int(sorted_keys[a]), order[a:b]) for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]


def _nearest_sq(tree: KDTree, query: np.ndarray, bound: float, scale: float) -> np.ndarray:
    """Squared distance (m,) of every query point to ``tree``, given an upper bound of them all."""
    d, idx = query_tree(tree, query, _slack(bound, scale))
    lost = idx < 0
    if lost.any():  # rounding put a point just beyond the bound: search it without one
        d[lost] = query_tree(tree, query[lost])[0]
    return d


def rigid_copy_chamfer(
    points: Tensor, pose_x: Tensor, pose_y: Tensor, cloud: Tensor | None = None, workers: int = 1,
    trees: dict[int, KDTree] | None = None,
) -> CopyDistances:
    """Chamfer distances of K pairs of posed copies of canonical clouds, one KD-tree per cloud.

    points: (C, N, 3) canonical clouds; pose_x, pose_y: (K, 7) ``[t, q]``; cloud: (K,) long, the
    canonical cloud of pair k (None: pair k uses cloud k, K = C). Pair k compares
    ``X_k = pose_x[k](p)`` with ``Y_k = pose_y[k](p)`` for ``p = points[cloud[k]]`` (world frame).
    trees: prebuilt :func:`canonical_trees` of ``points`` (built here when None); all pairs of one
    cloud are answered by one search of its tree. workers: KD-tree threads (-1: all cores).
    Returns :class:`CopyDistances`.
    """
    k = len(pose_x)
    if pose_x.shape != (k, 7) or pose_y.shape != (k, 7):
        raise ValueError(f"poses must be (K, 7), got {tuple(pose_x.shape)} and {tuple(pose_y.shape)}")
    if cloud is None:
        if len(points) != k:
            raise ValueError(f"{k} pose pairs for {len(points)} clouds: give cloud= to say which is which")
        cloud_np = np.arange(k)
    else:
        cloud_np = cloud.detach().cpu().long().numpy()
    n = points.shape[1]
    if k == 0:
        empty = torch.zeros(0, n, dtype=torch.float64)
        return CopyDistances(torch.zeros(0, dtype=torch.float64), empty, empty.clone())
    if trees is None:
        trees = canonical_trees(points, cloud_np.tolist())
    canon = points.detach().to("cpu", torch.float64).numpy()
    src = canon[cloud_np]  # (K, N, 3)
    rx, tx = _pose_arrays(pose_x)
    ry, ty = _pose_arrays(pose_y)
    # Relative pose of X seen from Y's canonical frame, M = Y^-1 X: q_xy = M p, q_yx = M^-1 p.
    rel_r = ry.transpose(0, 2, 1) @ rx
    rel_t = ((tx - ty)[:, None] @ ry)[:, 0]
    same = (pose_x.detach().cpu() == pose_y.detach().cpu()).all(1).numpy()
    rel_r[same], rel_t[same] = np.eye(3), 0.0  # identical poses: exactly the same cloud, not ~1e-16 off
    q_xy = _posed(src, rel_r, rel_t)
    q_yx = (src - rel_t[:, None]) @ rel_r
    bounds = np.sqrt(np.square(q_xy - src).sum(-1).max(-1))  # (K,) max_i |X_i - Y_i|
    scale = _coordinate_scale(canon, tx, ty)
    d_xy = np.empty((k, n))
    d_yx = np.empty((k, n))

    def search(c: int, pairs: np.ndarray) -> None:
        m = len(pairs) * n
        query = np.concatenate([q_xy[pairs].reshape(-1, 3), q_yx[pairs].reshape(-1, 3)])
        d = _nearest_sq(trees[c], query, float(bounds[pairs].max()), scale)
        d_xy[pairs] = d[:m].reshape(-1, n)
        d_yx[pairs] = d[m:].reshape(-1, n)

    search_in_threads([partial(search, c, pairs) for c, pairs in _group_by(cloud_np)], workers)
    cd = d_xy.mean(-1) + d_yx.mean(-1)
    return CopyDistances(torch.from_numpy(cd), torch.from_numpy(d_xy), torch.from_numpy(d_yx))


def _box_gap_sq(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Squared distance between axis-aligned boxes (..., 3) (0 where they overlap)."""
    gap = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.square(gap).sum(-1)


def _posed_boxes(lo: np.ndarray, hi: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned boxes (K, 3) x 2 that contain canonical boxes ``[lo, hi]`` (K, 3) posed."""
    center = ((lo + hi) / 2)[:, None] @ rot.transpose(0, 2, 1)
    half = ((hi - lo) / 2)[:, None] @ np.abs(rot).transpose(0, 2, 1)
    center, half = center[:, 0] + trans, half[:, 0]
    return center - half, center + half


def _union_distances(
    own: np.ndarray, x: np.ndarray, x_box: tuple[np.ndarray, np.ndarray], y_box: tuple[np.ndarray, np.ndarray],
    rot_y: np.ndarray, trans_y: np.ndarray, part_offsets: np.ndarray, trees: dict[int, KDTree], scale: float,
) -> np.ndarray:
    """Squared distance of every point of ``x`` (K, N, 3) to the union of its shape's Y parts.

    own: (K, N) squared distances of each ``x[s]`` point to Y part s (its own part's copy), an
    upper bound that the other parts of the shape can only lower. Y part j is ``pose_j(p_j)`` with
    ``(rot_y[j], trans_y[j])`` and canonical tree ``trees[j]``; ``*_box``: (lo, hi) (K, 3) world
    boxes containing each part. A point of ``x[s]`` is searched in Y part j only when it is nearer
    to part j's box than its bound. Returns (K, N).
    """
    d = own.copy()
    (x_lo, x_hi), (y_lo, y_hi) = x_box, y_box
    counts = np.diff(part_offsets)
    sq = counts * counts
    # Every ordered pair (s, j), s != j, of parts of one shape.
    pair_shape = np.repeat(np.arange(len(counts)), sq)
    within = np.arange(int(sq.sum())) - np.repeat(np.cumsum(sq) - sq, sq)
    n_of = counts[pair_shape]
    s_idx = part_offsets[:-1][pair_shape] + within // n_of
    j_idx = part_offsets[:-1][pair_shape] + within % n_of
    keep = s_idx != j_idx
    keep[keep] = _box_gap_sq(x_lo[s_idx[keep]], x_hi[s_idx[keep]], y_lo[j_idx[keep]], y_hi[j_idx[keep]]) < d.max(1)[
        s_idx[keep]]
    if not keep.any():
        return d
    s_idx, j_idx = s_idx[keep], j_idx[keep]
    for j, pos in _group_by(j_idx):
        near = s_idx[pos]
        pts = x[near]  # (m, N, 3)
        point_gap = np.square(np.maximum(np.maximum(y_lo[j] - pts, pts - y_hi[j]), 0.0)).sum(-1)
        part_i, point_i = np.nonzero(point_gap < d[near])
        if len(part_i) == 0:
            continue
        parts = near[part_i]
        bound = math.sqrt(float(d[parts, point_i].max()))
        dist, nn = query_tree(trees[j], _to_frame(x[parts, point_i], rot_y[j], trans_y[j]), _slack(bound, scale))
        d[parts, point_i] = np.minimum(d[parts, point_i], dist)  # inf where none was nearer than the bound
    return d


def assembled_chamfer(
    points: Tensor, pose_x: Tensor, pose_y: Tensor, part_offsets: Tensor, parts: CopyDistances | None = None,
    workers: int = 1, trees: dict[int, KDTree] | None = None,
) -> Tensor:
    """Chamfer distance between two assemblies of the same parts, per shape. (B,) float64.

    points: (T, N, 3) canonical part clouds of B shapes packed by ``part_offsets`` (B+1,); shape b
    is the union of ``pose_x[s](p_s)`` (cloud X) against the union of ``pose_y[s](p_s)`` (cloud Y)
    over its parts s, every point counted (means over P_b * N points per direction). parts: the
    :func:`rigid_copy_chamfer` of the same poses (computed here when None), whose per-point
    distances bound the search; trees: prebuilt :func:`canonical_trees` of ``points``.
    """
    if trees is None:
        trees = canonical_trees(points)
    if parts is None:
        parts = rigid_copy_chamfer(points, pose_x, pose_y, workers=workers, trees=trees)
    offsets = part_offsets.detach().cpu().long().numpy()
    counts = np.diff(offsets)
    n = points.shape[1]
    own_xy, own_yx = parts.x_to_y.numpy(), parts.y_to_x.numpy()
    sums = own_xy.sum(1) + own_yx.sum(1)
    if (counts > 1).any() and (own_xy.max() > 0 or own_yx.max() > 0):
        canon = points.detach().to("cpu", torch.float64).numpy()
        rx, tx = _pose_arrays(pose_x)
        ry, ty = _pose_arrays(pose_y)
        lo, hi = canon.min(1), canon.max(1)
        x_box, y_box = _posed_boxes(lo, hi, rx, tx), _posed_boxes(lo, hi, ry, ty)
        scale = _coordinate_scale(canon, tx, ty)
        with kdtree_threads(workers):
            d_xy = _union_distances(own_xy, _posed(canon, rx, tx), x_box, y_box, ry, ty, offsets, trees, scale)
            d_yx = _union_distances(own_yx, _posed(canon, ry, ty), y_box, x_box, rx, tx, offsets, trees, scale)
        sums = d_xy.sum(1) + d_yx.sum(1)
    shape_of = np.repeat(np.arange(len(counts)), counts)
    total = np.zeros(len(counts))
    np.add.at(total, shape_of, sums)
    return torch.from_numpy(total / (counts * n))
