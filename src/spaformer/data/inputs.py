"""What the model sees of a shape, computed from the part geometry alone (DESIGN section 2).

A record's stored arrays serve the benchmark: its ``geo_ids`` may use semantic labels (matching and
metrics), and every part keeps all of its stored points (metrics are computed on them). The
*model* must get only what a user's part files give, computed one way in training, ``evaluate`` and
``assemble``:

- ``input_points`` (P, n, 3): a subset of ``n`` of each part's canonical points (all of them when
  ``InputConfig.points`` is None), a fresh random subset per epoch when training resamples, else a
  subset fixed by the shape id; optionally with Gaussian jitter (training only);
- ``input_geo_ids`` (P,): geometric groups by the box extents of every stored point alone
  (:func:`~spaformer.data.groups.geometric_groups` without labels; not of the subset, whose
  extents vary from draw to draw), numbered by first appearance in assembly order.

Frames: every array is in the parts' canonical frames of the record (normalised units).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spaformer.data.groups import GROUP_TOLERANCE, geometric_groups


@dataclass(frozen=True)
class InputConfig:
    """How the model's input is drawn from a record.

    points: points per part the model sees (None: every stored point); resample: a fresh random
    subset every epoch (training) instead of one fixed per shape; jitter: standard deviation of the
    Gaussian noise added to the model's points, in normalised units (0: none; training only).
    """

    points: int | None = None
    resample: bool = False
    jitter: float = 0.0

    def __post_init__(self) -> None:
        if self.points is not None and (isinstance(self.points, bool) or self.points < 1):
            raise ValueError(f"points per part for the model must be >= 1 or None, got {self.points!r}")
        if not (self.jitter >= 0 and np.isfinite(self.jitter)):
            raise ValueError(f"jitter must be a finite number >= 0, got {self.jitter!r}")

    def for_evaluation(self) -> InputConfig:
        """The same point count, without anything random beyond the fixed per-shape subset."""
        return InputConfig(points=self.points)


ALL_POINTS = InputConfig()  # the default: the model reads every stored point, nothing random


def shape_seed(seed: int, shape_id: str, epoch: int | None = None) -> list[int]:
    """The seed sequence of a shape's random draws: (seed, crc32(id)), plus the epoch when resampling."""
    key = [int(seed) & 0xFFFFFFFF, zlib.crc32(shape_id.encode())]
    return key if epoch is None else key + [int(epoch)]


def point_subset(num_parts: int, stored: int, n: int | None, rng: np.random.Generator) -> np.ndarray | None:
    """Indices (P, n) int64 of each part's model points among its ``stored`` points, or None for all.

    Without replacement (a random subset, each part drawn independently) when ``n <= stored``;
    when the model wants more points than are stored, every stored point is kept and the rest are
    repeats drawn at random.
    """
    if n is None or n == stored:
        return None
    if n < stored:
        return np.argsort(rng.random((num_parts, stored)), axis=1)[:, :n].astype(np.int64)
    extra = rng.integers(0, stored, size=(num_parts, n - stored))
    return np.concatenate([np.broadcast_to(np.arange(stored), (num_parts, stored)), extra], axis=1)


def input_groups(points: np.ndarray, tolerance: float = GROUP_TOLERANCE) -> np.ndarray:
    """Geometry-only groups (P,) int64 of parts given as canonical points (P, n, 3).

    Parts are equivalent when their box extents (max - min per canonical axis) agree within the
    group tolerance; numbered by first appearance in the given part order.
    """
    pts = np.asarray(points)
    extents = np.sort(pts.max(axis=1) - pts.min(axis=1), axis=1)[:, ::-1]
    return geometric_groups(extents, None, tolerance).astype(np.int64)


@dataclass(frozen=True)
class ModelInput:
    """The model's view of a shape's parts in sequence order.

    subset: (P, n, 3) float32 the chosen points, before jitter (training losses use these);
    points: (P, n, 3) float32 what the model reads (``subset`` plus jitter); geo_ids: (P,) int64.
    """

    subset: np.ndarray
    points: np.ndarray
    geo_ids: np.ndarray


def model_inputs(
    points: np.ndarray, config: InputConfig, seed_key: Sequence[int], part_keys: Sequence[int]
) -> ModelInput:
    """The :class:`ModelInput` of parts given as canonical points (P, N, 3) in sequence order.

    Part k's subset and then its jitter are drawn from ``default_rng([*seed_key, part_keys[k]])``
    (``seed_key``: see :func:`shape_seed`; ``part_keys``: (P,) one integer per part that does not
    depend on where the part stands, e.g. its index in the record), so a part gets the same points
    in every assembly order and whatever order a user passes the part files in.
    """
    pts = np.asarray(points, dtype=np.float32)
    p, n_stored = pts.shape[0], pts.shape[1]
    if len(part_keys) != p:
        raise ValueError(f"model_inputs: {len(part_keys)} part keys for {p} parts")
    groups = input_groups(pts)
    if config.points in (None, n_stored) and config.jitter == 0:
        return ModelInput(subset=pts, points=pts, geo_ids=groups)
    n = n_stored if config.points is None else config.points
    sub = np.empty((p, n, 3), dtype=np.float32)
    seen = np.empty_like(sub)
    key = [int(v) & 0xFFFFFFFF for v in seed_key]
    for k in range(p):
        rng = np.random.default_rng([*key, int(part_keys[k]) & 0xFFFFFFFF])
        idx = point_subset(1, n_stored, config.points, rng)
        sub[k] = pts[k] if idx is None else pts[k][idx[0]]
        seen[k] = sub[k] + rng.normal(0.0, config.jitter, size=(n, 3)) if config.jitter > 0 else sub[k]
    return ModelInput(subset=sub, points=seen, geo_ids=groups)
