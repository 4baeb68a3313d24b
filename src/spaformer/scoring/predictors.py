"""Trivial predictors, so metric values mean something before any model exists.

A predictor is a plain callable ``predict(batch: AssemblyBatch) -> Tensor (T, 7)`` of poses
``[t, q]`` for the batch's slots (CPU float32). Specs (:func:`parse_predictor`):

- ``identity``: every part at the origin, unrotated (``t = 0``, ``q = [1, 0, 0, 0]``);
- ``gt``: the GT poses (PA = CA = SR = 100 %, SCD = 0 by construction);
- ``noisy-gt:SIGMA``: GT translation + Gaussian noise of std SIGMA per coordinate, GT rotation
  composed with a rotation about a uniformly random axis by ``min(SIGMA |g|, pi)`` radians,
  ``g ~ N(0, 1)``. The random draws depend only on (seed, shape id, slot), never on batching, and
  the same draws are scaled by SIGMA, so a larger SIGMA moves every part further;
- ``mean-pose``: per category and assembly step, the mean GT translation of the train split's
  parts at that step (same order pattern), identity rotation. Steps the train split never
  reaches in a category use that category's mean over all its train parts.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.loader import AssemblyDataset
from spaformer.data.orders import DEFAULT_ORDER
from spaformer.data.store import AssemblyStore
from spaformer.geometry.rotation import IDENTITY_POSE, axis_angle_to_quat, quat_canonical, quat_multiply

Predictor = Callable[[AssemblyBatch], Tensor]
PREDICTOR_NAMES = ("identity", "gt", "noisy-gt:SIGMA", "mean-pose")


def identity_predictor(batch: AssemblyBatch) -> Tensor:
    """Every part at the origin with the identity rotation. -> (T, 7)."""
    return torch.tensor(IDENTITY_POSE, dtype=torch.float32).repeat(batch.num_parts, 1)


def gt_predictor(batch: AssemblyBatch) -> Tensor:
    """The GT poses (a copy). -> (T, 7)."""
    return batch.poses.detach().to("cpu", torch.float32).clone()


@dataclass(frozen=True)
class NoisyGT:
    """GT poses perturbed by noise of scale ``sigma`` (see the module docstring)."""

    sigma: float
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"noisy-gt: SIGMA must be a finite number >= 0, got {self.sigma}")

    def _draws(self, shape_id: str, n: int) -> np.ndarray:
        """Standard draws (n, 7): 3 translation normals, 3 axis normals, 1 angle normal."""
        rng = np.random.default_rng([self.seed, zlib.crc32(shape_id.encode())])
        return rng.standard_normal((n, 7))

    def __call__(self, batch: AssemblyBatch) -> Tensor:
        counts = batch.part_counts.tolist()
        draws = torch.from_numpy(np.concatenate([self._draws(s, n) for s, n in zip(batch.shape_ids, counts,
                                                                                     strict=True)]))
        gt = batch.poses.detach().to("cpu", torch.float64)
        t = gt[:, :3] + self.sigma * draws[:, :3]
        angle = (self.sigma * draws[:, 6].abs()).clamp(max=math.pi)
        noise_q = axis_angle_to_quat(draws[:, 3:6], angle)
        q = quat_canonical(quat_multiply(noise_q, gt[:, 3:]))
        return torch.cat([t, q], dim=1).float()


class MeanPose:
    """Mean GT translation per (category, assembly step) of a fitted split; identity rotation."""

    def __init__(self, table: dict[str, np.ndarray], fallback: dict[str, np.ndarray]):
        self.table = table  # category -> (P_c, 3) mean translation per step
        self.fallback = fallback  # category -> (3,) mean over all parts

    @classmethod
    def fit(
        cls, store: AssemblyStore, split: str = "train", order: str = DEFAULT_ORDER, seed: int = 0
    ) -> MeanPose:
        """Average the GT translations of ``split`` (in ``order``) per category and step."""
        ds = AssemblyDataset(store, split, order, seed)
        if len(ds) == 0:
            raise ValueError(f"{store.root}: split {split!r} is empty; mean-pose needs shapes to fit on")
        sums: dict[str, np.ndarray] = {}
        counts: dict[str, np.ndarray] = {}
        for i in range(len(ds)):
            s = ds[i]
            t = s.poses[:, :3].astype(np.float64)
            p = len(t)
            acc = sums.setdefault(s.category, np.zeros((0, 3)))
            cnt = counts.setdefault(s.category, np.zeros(0))
            if len(acc) < p:
                acc = np.concatenate([acc, np.zeros((p - len(acc), 3))])
                cnt = np.concatenate([cnt, np.zeros(p - len(cnt))])
            acc[:p] += t
            cnt[:p] += 1
            sums[s.category], counts[s.category] = acc, cnt
        table = {c: sums[c] / counts[c][:, None] for c in sums}
        fallback = {c: sums[c].sum(0) / counts[c].sum() for c in sums}
        return cls(table, fallback)

    def __call__(self, batch: AssemblyBatch) -> Tensor:
        out = torch.tensor(IDENTITY_POSE, dtype=torch.float32).repeat(batch.num_parts, 1)
        for i, (cat, sl) in enumerate(zip(batch.categories, batch.shape_slices, strict=True)):
            if cat not in self.table:
                raise ValueError(f"mean-pose: category {cat!r} of shape {batch.shape_ids[i]!r} has no shapes "
                                 f"in the fitted split (has: {', '.join(sorted(self.table))})")
            n = sl.stop - sl.start
            means = self.table[cat]
            t = np.repeat(self.fallback[cat][None], n, axis=0)
            k = min(n, len(means))
            t[:k] = means[:k]
            out[sl, :3] = torch.from_numpy(t).float()
        return out


def parse_predictor(
    spec: str, store: AssemblyStore | None = None, order: str = DEFAULT_ORDER, seed: int = 0
) -> Predictor:
    """The predictor named by ``spec`` (see the module docstring).

    ``store`` is needed by ``mean-pose`` (fitted on its train split in ``order``); ``seed`` fixes the
    noise of ``noisy-gt``. Raises ValueError naming the spec and the accepted forms.
    """
    accepted = ", ".join(PREDICTOR_NAMES)
    name, sep, arg = spec.strip().partition(":")
    if name == "identity" and not sep:
        return identity_predictor
    if name == "gt" and not sep:
        return gt_predictor
    if name == "noisy-gt":
        try:
            sigma = float(arg)
        except ValueError:
            raise ValueError(f"predictor {spec!r}: noisy-gt needs a noise scale, e.g. noisy-gt:0.05 "
                             f"(got {arg!r})") from None
        return NoisyGT(sigma, seed)
    if name == "mean-pose" and not sep:
        if store is None:
            raise ValueError("predictor 'mean-pose' needs a dataset to fit on")
        return MeanPose.fit(store, "train", order, seed)
    raise ValueError(f"unknown predictor {spec!r}; choose from {accepted}")
