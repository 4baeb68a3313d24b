"""Training on several datasets at once, each drawn with its own weight (a training mix).

A :class:`DatasetMixture` puts the training splits of several datasets in one index space
(dataset 0's shapes first, then dataset 1's, ...). An epoch is a fixed number of shapes
(:meth:`DatasetMixture.epoch_indices`): dataset k contributes ``round(shapes * w_k / sum(w))`` of
them, walking through a permutation of its shapes that continues across epochs (so every shape is
seen once before any is seen twice), and the whole epoch is shuffled. Everything depends only on
(seed, epoch): a resumed run replays the same epochs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch.utils.data import Dataset

from spaformer.data.loader import AssemblyDataset, Sample


def allocate_counts(total: int, weights: Sequence[float]) -> list[int]:
    """``total`` split in proportion to ``weights`` (largest remainders), summing to ``total``.

    Example: 10 by (1, 1, 1) -> [4, 3, 3]; 100 by (3, 1) -> [75, 25].
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or len(w) == 0 or (w < 0).any() or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError(f"mix weights must be finite, >= 0 and not all 0, got {list(weights)}")
    exact = total * w / w.sum()
    counts = np.floor(exact).astype(np.int64)
    short = total - int(counts.sum())
    for k in np.argsort(-(exact - counts), kind="stable")[:short]:
        counts[k] += 1
    return counts.tolist()


class DatasetMixture(Dataset):
    """Datasets ``parts`` as one dataset; ``weights`` (one per part) set their shares of an epoch."""

    def __init__(self, parts: Sequence[AssemblyDataset], weights: Sequence[float] | None = None):
        if not parts:
            raise ValueError("a dataset mixture needs at least one dataset")
        self.parts = list(parts)
        self.weights = [float(w) for w in (weights if weights is not None else [len(p) for p in parts])]
        if len(self.weights) != len(self.parts):
            raise ValueError(f"{len(self.weights)} mix weights for {len(self.parts)} datasets")
        allocate_counts(1, self.weights)  # validates the weights
        for p, w in zip(self.parts, self.weights, strict=True):
            if w > 0 and len(p) == 0:
                raise ValueError(f"{p.store.root}: no training shapes, but its mix weight is {w}")
        self.starts = np.concatenate([[0], np.cumsum([len(p) for p in self.parts])]).astype(np.int64)

    def __len__(self) -> int:
        return int(self.starts[-1])

    def __getitem__(self, i: int) -> Sample:
        k = int(np.searchsorted(self.starts, i, side="right")) - 1
        return self.parts[k][int(i - self.starts[k])]

    def set_epoch(self, epoch: int) -> None:
        for p in self.parts:
            p.set_epoch(epoch)

    def epoch_indices(self, seed: int, epoch: int, shapes: int) -> np.ndarray:
        """The ``shapes`` global indices (in shuffled order) of epoch ``epoch`` (module docstring)."""
        picks = []
        for k, count in enumerate(allocate_counts(shapes, self.weights)):
            n = len(self.parts[k])
            if count == 0 or n == 0:
                continue
            # Position in dataset k's endless stream of permutations (one per pass over its shapes).
            first = epoch * count
            passes = range(first // n, (first + count - 1) // n + 1)
            stream = np.concatenate([np.random.default_rng([seed, k, p]).permutation(n) for p in passes])
            offset = first - passes[0] * n
            picks.append(stream[offset : offset + count] + self.starts[k])
        order = np.concatenate(picks)
        return order[np.random.default_rng([seed, epoch, 7]).permutation(len(order))]
