"""Exact chamfer distance by nearest-neighbour search (DESIGN section 7).

``CD(X, Y) = mean_x min_y |x - y|^2 + mean_y min_x |x - y|^2``: squared Euclidean distances, a
mean per direction, both directions summed (the convention of all published part-assembly code).

The gradient of a chamfer distance flows only through each point's nearest neighbour. So the
neighbours are found without gradient (a KD-tree on CPU, a blocked ``cdist`` + ``argmin`` on GPU,
never the full distance matrix of a large cloud), and the distances are recomputed on the gathered
pairs with gradient. Value and gradient equal the dense formula; memory is linear in the points.

Many independent pairs of clouds (all parts of a batch, all shapes of a batch) are solved at once:
the clouds are packed end to end (``offsets`` mark where each cloud starts). On the CPU, small
clouds share a KD-tree, moved far apart from each other so that no query ever returns a neighbour
from another pair; on the GPU, small pairs share one padded distance block.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import torch
from torch import Tensor

from spaformer.geometry.kdtree import build_tree, query_tree, search_in_threads

# Elements of one distance block on the blocked (GPU) path: bounded memory (256 MB in float32).
_BLOCK_ELEMENTS = 1 << 26
# Points per KD-tree on the CPU path: clouds are grouped into trees of about this size (measured on
# 2 cores: 320 pairs of 1000 points take 25 % less time than with one tree for all, 4 pairs of
# 20,000 points 10 % less, tiny clouds the same).
_TREE_POINTS = 1024


def chamfer_dense(x: Tensor, y: Tensor) -> Tensor:
    """Reference chamfer from the full squared-distance matrix. (..., N, 3) x (..., M, 3) -> (...).

    Memory is O(N * M): use only for small clouds and for tests and benchmarks. Both clouds are
    first moved by their joint mean (no effect on the value or gradient), because ``torch.cdist``
    computes ``|x|^2 + |y|^2 - 2 x.y``, which loses every digit for clouds far from the origin.
    """
    center = torch.cat([x, y], dim=-2).mean(dim=-2, keepdim=True).detach()
    d = torch.cdist(x - center, y - center).square()
    return d.min(dim=-1).values.mean(-1) + d.min(dim=-2).values.mean(-1)


def _segment_ids(offsets: Tensor) -> Tensor:
    """Cloud index of every packed point. ``offsets``: (K+1,) -> (offsets[-1],) long."""
    counts = offsets[1:] - offsets[:-1]
    return torch.repeat_interleave(torch.arange(len(counts), device=offsets.device), counts)


def _check_packed(points: Tensor, offsets: Tensor, name: str) -> None:
    if not isinstance(points, Tensor) or points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"{name}: expected packed points of shape (n, 3), got {tuple(points.shape)}")
    if not points.is_floating_point():
        raise ValueError(f"{name}: expected floating-point coordinates, got {points.dtype}")
    malformed = not isinstance(offsets, Tensor) or offsets.ndim != 1 or offsets.numel() == 0
    if malformed or offsets.is_floating_point():
        raise ValueError(f"{name}: offsets must be a 1-D integer tensor (K+1,)")
    if int(offsets[0]) != 0 or int(offsets[-1]) != points.shape[0]:
        raise ValueError(f"{name}: offsets must start at 0 and end at {points.shape[0]}")
    if bool((offsets[1:] <= offsets[:-1]).any()):
        raise ValueError(f"{name}: every cloud needs at least one point (offsets must increase)")
    values = points.detach()
    if values.device.type == "cpu" and values.dtype in (torch.float32, torch.float64):
        finite = bool(np.isfinite(values.numpy()).all())  # several times faster than torch on the CPU
    else:
        finite = bool(torch.isfinite(values).all())
    if not finite:
        raise ValueError(f"{name}: contains NaN or infinite coordinates")


def _tree_chunks(s_bounds: np.ndarray, r_bounds: np.ndarray, limit: int) -> list[tuple[int, int]]:
    """Split clouds 0..K-1 into consecutive ranges [k0, k1) of at most ``limit`` points per side (at
    least one cloud each). ``*_bounds``: (K+1,) start of every cloud in the sorted points."""
    chunks, k0, n_clouds = [], 0, len(s_bounds) - 1
    while k0 < n_clouds:
        k1 = k0 + 1
        while (k1 < n_clouds and s_bounds[k1 + 1] - s_bounds[k0] <= limit
               and r_bounds[k1 + 1] - r_bounds[k0] <= limit):
            k1 += 1
        chunks.append((k0, k1))
        k0 = k1
    return chunks


def _kdtree_nn(
    src: Tensor, src_ids: Tensor, ref: Tensor, ref_ids: Tensor, workers: int, both_ways: bool,
    max_distance: float = math.inf,
) -> tuple[Tensor, Tensor | None]:
    """Nearest ``ref`` index of every ``src`` point within its cloud pair (and, if ``both_ways``, the
    nearest ``src`` index of every ``ref`` point), by KD-trees (CPU); -1 where none is closer than
    ``max_distance``.

    Clouds are grouped into trees of about ``_TREE_POINTS`` points (small trees stay in cache; one
    tree for many tiny clouds saves the per-tree cost). Within a tree, each pair is moved to its own
    slot along x, further from every other pair than any distance within a pair, so no query can
    return a point of another pair.
    """
    s = src.detach().to("cpu", torch.float64).numpy()
    r = ref.detach().to("cpu", torch.float64).numpy()
    s_ids, r_ids = src_ids.cpu().numpy(), ref_ids.cpu().numpy()
    if len(s) == 0 or len(r) == 0:
        if len(s):
            raise ValueError("nearest_neighbors: a cloud of src has an empty reference cloud")
        back = torch.zeros(len(r), dtype=torch.long, device=src.device) if both_ways else None
        return torch.zeros(0, dtype=torch.long, device=src.device), back
    n_clouds = int(max(s_ids.max(), r_ids.max())) + 1
    s_bounds = np.concatenate([[0], np.cumsum(np.bincount(s_ids, minlength=n_clouds))])
    r_bounds = np.concatenate([[0], np.cumsum(np.bincount(r_ids, minlength=n_clouds))])
    both = np.concatenate([s, r])
    lo, hi = both.min(axis=0), both.max(axis=0)
    center = (lo + hi) / 2
    span = float((hi - lo).max()) / 2
    # Within a pair every distance is < 2*sqrt(3)*span; across pairs every distance is > spacing - 2*span.
    spacing = 6.0 * span + 1.0
    s_order, r_order = np.argsort(s_ids, kind="stable"), np.argsort(r_ids, kind="stable")
    s_shift = s[s_order] - center
    s_shift[:, 0] += s_ids[s_order] * spacing
    r_shift = r[r_order] - center
    r_shift[:, 0] += r_ids[r_order] * spacing
    nn_sorted = np.empty(len(s), dtype=np.int64)
    back_sorted = np.empty(len(r), dtype=np.int64) if both_ways else None
    chunks = _tree_chunks(s_bounds, r_bounds, _TREE_POINTS)
    for k0, k1 in chunks:
        s0, s1, r0, r1 = s_bounds[k0], s_bounds[k1], r_bounds[k0], r_bounds[k1]
        if s1 > s0 and r1 == r0:
            raise ValueError("nearest_neighbors: a cloud of src has an empty reference cloud")
        if back_sorted is not None and r1 > r0 and s1 == s0:
            raise ValueError("nearest_neighbors: a cloud of ref has an empty source cloud")

    def search(s0: int, s1: int, r0: int, r1: int) -> None:
        if s1 > s0:
            idx = query_tree(build_tree(r_shift[r0:r1]), s_shift[s0:s1], max_distance)[1]
            nn_sorted[s0:s1] = np.where(idx < 0, -1, idx + r0)
        if back_sorted is not None and r1 > r0:
            idx = query_tree(build_tree(s_shift[s0:s1]), r_shift[r0:r1], max_distance)[1]
            back_sorted[r0:r1] = np.where(idx < 0, -1, idx + s0)

    search_in_threads([partial(search, s_bounds[k0], s_bounds[k1], r_bounds[k0], r_bounds[k1])
                       for k0, k1 in chunks], workers)
    nn = np.empty(len(s), dtype=np.int64)
    nn[s_order] = np.where(nn_sorted >= 0, r_order[nn_sorted], -1)
    back = None
    if back_sorted is not None:
        nn_back = np.empty(len(r), dtype=np.int64)
        nn_back[r_order] = np.where(back_sorted >= 0, s_order[back_sorted], -1)
        back = torch.from_numpy(nn_back).to(src.device)
    return torch.from_numpy(nn).to(src.device), back


def _nn_kdtree(
    src: Tensor, src_ids: Tensor, ref: Tensor, ref_ids: Tensor, workers: int, max_distance: float = math.inf
) -> Tensor:
    """For each ``src`` point, the index of its nearest ``ref`` point of the same cloud id (CPU)."""
    return _kdtree_nn(src, src_ids, ref, ref_ids, workers, both_ways=False, max_distance=max_distance)[0]


def _nn_blocked(src: Tensor, src_ids: Tensor, ref: Tensor, ref_ids: Tensor) -> Tensor:
    """Same as :func:`_nn_kdtree` by blocked brute force (for GPU tensors); never the full matrix.

    ``ref_ids`` must be sorted (packed clouds); ``src_ids`` may be in any order. Small clouds are
    solved many at once, padded to a common size; a cloud pair too large for one block is split
    into blocks of queries and references. Every pair is centred on its reference cloud's mean and
    distances are computed from coordinate differences (not ``|x|^2 + |y|^2 - 2 x.y``), so the
    neighbours are exact also for clouds far from the origin.
    """
    out = torch.empty(len(src), dtype=torch.long, device=src.device)
    if len(src) == 0:
        return out
    if len(ref) == 0:
        raise ValueError("nearest_neighbors: a cloud of src has no reference cloud")
    n_clouds = int(torch.maximum(src_ids.max(), ref_ids.max())) + 1
    src_order = torch.argsort(src_ids, stable=True)
    bins = torch.arange(n_clouds + 1, device=src.device)
    s_off = torch.searchsorted(src_ids[src_order], bins).tolist()
    r_off = torch.searchsorted(ref_ids.to(src.device), bins).tolist()
    s_cnt = [s_off[k + 1] - s_off[k] for k in range(n_clouds)]
    r_cnt = [r_off[k + 1] - r_off[k] for k in range(n_clouds)]
    if any(sc > 0 and rc == 0 for sc, rc in zip(s_cnt, r_cnt, strict=True)):
        raise ValueError("nearest_neighbors: a cloud of src has an empty reference cloud")
    src_sorted = src.detach()[src_order]
    ref = ref.detach()
    with torch.no_grad():
        k = 0
        while k < n_clouds:
            n_max, m_max, k_end = s_cnt[k], r_cnt[k], k + 1
            while k_end < n_clouds:
                n2, m2 = max(n_max, s_cnt[k_end]), max(m_max, r_cnt[k_end])
                if (k_end + 1 - k) * n2 * m2 > _BLOCK_ELEMENTS:
                    break
                n_max, m_max, k_end = n2, m2, k_end + 1
            if n_max == 0:
                pass
            elif k_end - k == 1 and n_max * m_max > _BLOCK_ELEMENTS:
                out[src_order[s_off[k] : s_off[k + 1]]] = _nn_one_pair_blocked(
                    src_sorted[s_off[k] : s_off[k + 1]], ref[r_off[k] : r_off[k + 1]]
                ) + r_off[k]
            else:
                out[src_order[s_off[k] : s_off[k_end]]] = _nn_padded(
                    src_sorted, s_off, ref, r_off, k, k_end, n_max, m_max
                )
            k = k_end
    return out


def _pad_range(
    points: Tensor, off: list[int], k0: int, k1: int, length: int
) -> tuple[Tensor, Tensor, Tensor]:
    """Clouds k0..k1-1 of packed ``points`` padded with zeros -> (c, length, 3), mask (c, length),
    and (2, n) the (cloud, position) of every packed point of the range."""
    c = k1 - k0
    counts = torch.tensor([off[k + 1] - off[k] for k in range(k0, k1)], device=points.device)
    cloud = torch.repeat_interleave(torch.arange(c, device=points.device), counts)
    starts = torch.tensor(off[k0:k1], device=points.device) - off[k0]
    pos = torch.arange(off[k1] - off[k0], device=points.device) - starts[cloud]
    padded = points.new_zeros(c, length, 3)
    padded[cloud, pos] = points[off[k0] : off[k1]]
    mask = torch.arange(length, device=points.device)[None, :] < counts[:, None]
    return padded, mask, torch.stack([cloud, pos])


def _nn_padded(
    src_sorted: Tensor, s_off: list[int], ref: Tensor, r_off: list[int],
    k0: int, k1: int, n_max: int, m_max: int,
) -> Tensor:
    """Nearest ``ref`` index of every src point of clouds k0..k1-1, solved as one padded batch."""
    s_pad, _, s_where = _pad_range(src_sorted, s_off, k0, k1, n_max)
    r_pad, r_mask, _ = _pad_range(ref, r_off, k0, k1, m_max)
    center = r_pad.sum(dim=1, keepdim=True) / r_mask.sum(dim=1).clamp_min(1)[:, None, None].to(ref.dtype)
    d = torch.cdist(s_pad - center, r_pad - center, compute_mode="donot_use_mm_for_euclid_dist")
    d.masked_fill_(~r_mask[:, None, :], float("inf"))
    local = d.argmin(dim=-1)[s_where[0], s_where[1]]
    r_start = torch.tensor(r_off[k0:k1], device=ref.device)
    return local + r_start[s_where[0]]


def _nn_one_pair_blocked(s: Tensor, r: Tensor) -> Tensor:
    """Nearest index into ``r`` (m, 3) of every point of ``s`` (n, 3), in bounded-memory blocks."""
    center = r.mean(dim=0)
    s, r = s - center, r - center
    r_block = min(len(r), 8192)
    q_block = max(1, _BLOCK_ELEMENTS // r_block)
    out = torch.empty(len(s), dtype=torch.long, device=s.device)
    for q0 in range(0, len(s), q_block):
        q = s[q0 : q0 + q_block]
        best_d = torch.full((len(q),), float("inf"), device=s.device, dtype=s.dtype)
        best_i = torch.zeros(len(q), dtype=torch.long, device=s.device)
        for b0 in range(0, len(r), r_block):
            d = torch.cdist(q, r[b0 : b0 + r_block], compute_mode="donot_use_mm_for_euclid_dist")
            dmin, imin = d.min(dim=1)
            better = dmin < best_d
            best_d = torch.where(better, dmin, best_d)
            best_i = torch.where(better, imin + b0, best_i)
        out[q0 : q0 + q_block] = best_i
    return out


def nearest_neighbors(
    src: Tensor, src_offsets: Tensor, ref: Tensor, ref_offsets: Tensor, workers: int = 1,
    max_distance: float | None = None,
) -> Tensor:
    """Index into ``ref`` of each ``src`` point's nearest neighbour within the same cloud pair.

    ``src``: (Ns, 3) packed clouds with ``src_offsets`` (K+1,); ``ref``: (Nr, 3) with ``ref_offsets``
    (K+1,). Returns (Ns,) long, without gradient. ``workers`` is the KD-tree's thread count (-1: all).
    ``max_distance``: points with no neighbour closer than this (Euclidean) distance get -1; the
    search is much faster when most points have none (e.g. looking for contacts).
    """
    if len(src_offsets) != len(ref_offsets):
        raise ValueError(f"nearest_neighbors: src has {len(src_offsets) - 1} clouds but ref has "
                         f"{len(ref_offsets) - 1}")
    if bool(((src_offsets[1:] > src_offsets[:-1]) & (ref_offsets[1:] == ref_offsets[:-1])).any()):
        raise ValueError("nearest_neighbors: a cloud of src has an empty reference cloud")
    src_ids, ref_ids = _segment_ids(src_offsets), _segment_ids(ref_offsets)
    bound = math.inf if max_distance is None else float(max_distance)
    if src.device.type == "cpu":
        return _nn_kdtree(src, src_ids, ref, ref_ids, workers, bound)
    nn = _nn_blocked(src, src_ids, ref, ref_ids)
    if max_distance is not None:
        near = (src.detach() - ref.detach()[nn]).norm(dim=-1) < bound
        nn = torch.where(near, nn, torch.full_like(nn, -1))
    return nn


def _nn_both_ways(x: Tensor, x_ids: Tensor, y: Tensor, y_ids: Tensor, workers: int) -> tuple[Tensor, Tensor]:
    """Nearest ``y`` index of each ``x`` point and nearest ``x`` index of each ``y`` point, per pair."""
    if x.device.type == "cpu":
        nn_xy, nn_yx = _kdtree_nn(x, x_ids, y, y_ids, workers, both_ways=True)
        return nn_xy, nn_yx
    return _nn_blocked(x, x_ids, y, y_ids), _nn_blocked(y, y_ids, x, x_ids)


def chamfer_packed(
    x: Tensor, x_offsets: Tensor, y: Tensor, y_offsets: Tensor, workers: int = 1
) -> Tensor:
    """Chamfer distance of K cloud pairs given packed: cloud k of ``x`` against cloud k of ``y``.

    ``x``: (Nx, 3) with ``x_offsets`` (K+1,); ``y``: (Ny, 3) with ``y_offsets`` (K+1,); clouds may
    differ in size. Returns (K,), differentiable in ``x`` and ``y``.
    """
    _check_packed(x, x_offsets, "x")
    _check_packed(y, y_offsets, "y")
    if len(x_offsets) != len(y_offsets):
        raise ValueError(f"x has {len(x_offsets) - 1} clouds but y has {len(y_offsets) - 1}")
    if len(x_offsets) == 1:
        return x.new_zeros(0)
    x_ids, y_ids = _segment_ids(x_offsets), _segment_ids(y_offsets)
    nn_xy, nn_yx = _nn_both_ways(x, x_ids, y, y_ids, workers)
    # index_select, not y[nn]: its backward is an index_add, several times faster than index_put.
    d_xy = (x - y.index_select(0, nn_xy)).square().sum(-1)
    d_yx = (y - x.index_select(0, nn_yx)).square().sum(-1)
    k = len(x_offsets) - 1
    x_counts = (x_offsets[1:] - x_offsets[:-1]).to(x.dtype)
    y_counts = (y_offsets[1:] - y_offsets[:-1]).to(y.dtype)
    sum_xy = torch.zeros(k, dtype=d_xy.dtype, device=x.device).index_add(0, x_ids, d_xy)
    sum_yx = torch.zeros(k, dtype=d_yx.dtype, device=y.device).index_add(0, y_ids, d_yx)
    return sum_xy / x_counts + sum_yx / y_counts


def chamfer_batched(x: Tensor, y: Tensor, workers: int = 1) -> Tensor:
    """Chamfer distance of K cloud pairs of equal sizes. (K, N, 3) x (K, M, 3) -> (K,)."""
    if x.ndim != 3 or y.ndim != 3 or x.shape[0] != y.shape[0] or x.shape[-1] != 3 or y.shape[-1] != 3:
        raise ValueError(f"expected (K, N, 3) and (K, M, 3), got {tuple(x.shape)} and {tuple(y.shape)}")
    k, n, m = x.shape[0], x.shape[1], y.shape[1]
    if k == 0:
        return x.new_zeros(0)
    x_off = torch.arange(k + 1, device=x.device) * n
    y_off = torch.arange(k + 1, device=y.device) * m
    return chamfer_packed(x.reshape(-1, 3), x_off, y.reshape(-1, 3), y_off, workers)


def chamfer_distance(x: Tensor, y: Tensor, workers: int = 1) -> Tensor:
    """Chamfer distance of two clouds. (N, 3) x (M, 3) -> scalar, differentiable."""
    if x.ndim != 2 or y.ndim != 2 or x.shape[-1] != 3 or y.shape[-1] != 3:
        raise ValueError(f"expected clouds (N, 3) and (M, 3), got {tuple(x.shape)} and {tuple(y.shape)}")
    return chamfer_batched(x[None], y[None], workers)[0]
