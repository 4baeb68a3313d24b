"""Exact nearest-neighbour search on the CPU: KD-trees with a bounded thread count.

The trees are pykdtree's (C, float64, queries release the GIL): on 1000-point part clouds it builds
and queries about twice as fast as scipy's ``cKDTree`` (measured on this 2-core machine: build +
1000 queries 0.28 ms vs 0.55 ms). Its queries are OpenMP loops over the query points; for the
small clouds of part assembly (a few thousand points per call) the parallel loop costs more than
it gains, and on a busy machine OpenMP's spinning threads slow it down several times (1000 trees:
0.79 s with one thread, 1.67 s with two, while two other processes ran). So every search runs
inside :func:`kdtree_threads`, which sets the OpenMP thread count of the calling thread (``workers``
threads; ``-1``: all cores) and restores it afterwards; callers parallelise over batches instead,
or over the trees of one search with :func:`search_in_threads` (Python threads, one OpenMP thread
each: no spinning barrier, since the queries release the GIL).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np
from pykdtree.kdtree import KDTree
from threadpoolctl import threadpool_limits


def thread_count(workers: int) -> int:
    """The number of threads ``workers`` stands for: itself when >= 1, all cores when -1."""
    if workers == -1:
        return os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers must be >= 1 or -1 (all cores), got {workers}")
    return int(workers)


@contextmanager
def kdtree_threads(workers: int = 1) -> Iterator[None]:
    """Run the KD-tree searches of the block with ``workers`` OpenMP threads (-1: all cores).

    Applies to the calling thread only, so concurrent callers in other threads keep their own count.
    """
    with threadpool_limits(limits=thread_count(workers), user_api="openmp"):
        yield


def search_in_threads(searches: Sequence[Callable[[], None]], workers: int = 1) -> None:
    """Run independent KD-tree searches (callables that write their own results) on ``workers``
    threads (-1: all cores).

    With several searches they are split into ``workers`` consecutive groups, each run by one
    Python thread with one OpenMP thread; with one search (or one worker), it runs here with
    ``workers`` OpenMP threads. Errors are raised here, as from a plain loop.
    """
    threads = min(thread_count(workers), len(searches))
    if threads <= 1:
        with kdtree_threads(workers):
            for search in searches:
                search()
        return

    def run(group: Sequence[Callable[[], None]]) -> None:
        with kdtree_threads(1):
            for search in group:
                search()

    bounds = [round(i * len(searches) / threads) for i in range(threads + 1)]
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="kdtree") as pool:
        for future in [pool.submit(run, searches[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]:
            future.result()


def build_tree(points: np.ndarray) -> KDTree:
    """A KD-tree over ``points`` (n, 3), n >= 1, kept in float64."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"a KD-tree needs points of shape (n >= 1, 3), got {pts.shape}")
    return KDTree(pts)


def nearest_sq_distances(tree: KDTree, points: np.ndarray, k: int) -> np.ndarray:
    """Squared distances (m, k) float64 from every query point (m, 3) to its ``k`` nearest tree
    points, nearest first (a query point that is also a tree point has itself first, at 0). Call
    inside :func:`kdtree_threads`."""
    if k < 1 or k > tree.n:
        raise ValueError(f"k must be 1 to the tree's {tree.n} points, got {k}")
    q = np.ascontiguousarray(points, dtype=np.float64)
    d, _ = tree.query(q, k=k, sqr_dists=True)
    return np.asarray(d, dtype=np.float64).reshape(len(q), k)


def query_tree(tree: KDTree, points: np.ndarray, max_distance: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """Nearest tree point of every query point (m, 3): squared distances (m,) float64 and indices
    (m,) int64; where no tree point is closer than ``max_distance`` (Euclidean) the index is -1
    and the distance inf. Call inside :func:`kdtree_threads`."""
    q = np.ascontiguousarray(points, dtype=np.float64)
    if len(q) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    bound = None if math.isinf(max_distance) else float(max_distance)
    d, idx = tree.query(q, k=1, distance_upper_bound=bound, sqr_dists=True)
    idx = idx.astype(np.int64)
    missing = idx >= tree.n
    if missing.any():
        idx[missing] = -1
        d = np.where(missing, np.inf, d)
    return d, idx
