"""torch Dataset over a packed dataset split, in assembly order, and the packing collate."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from spaformer.data.augment import NO_MERGE, MergeConfig, merge_touching_parts
from spaformer.data.batch import AssemblyBatch
from spaformer.data.groups import renumber_first_appearance
from spaformer.data.inputs import ALL_POINTS, InputConfig, model_inputs, shape_seed
from spaformer.data.orders import DEFAULT_ORDER, ORDER_PATTERNS, assembly_order
from spaformer.data.record import Assembly
from spaformer.data.store import AssemblyStore


@dataclass(frozen=True)
class Sample:
    """One shape with its parts in assembly order (see :class:`AssemblyBatch` for the fields)."""

    points: np.ndarray
    input_points: np.ndarray
    input_geo_ids: np.ndarray
    poses: np.ndarray
    geo_ids: np.ndarray
    sym: np.ndarray
    contacts: np.ndarray
    order: np.ndarray
    index: int
    shape_id: str
    category: str


def to_sequence(
    a: Assembly,
    order: np.ndarray,
    index: int = -1,
    inputs: InputConfig = ALL_POINTS,
    seed_key: Sequence[int] | None = None,
    part_keys: Sequence[int] | None = None,
    keep_stored_points: bool = True,
) -> Sample:
    """Reorder a record's parts so slot k holds part ``order[k]``; contacts follow the new slots.

    The model's input (:func:`~spaformer.data.inputs.model_inputs`) is drawn from the reordered
    parts with ``seed_key`` (default: the shape id alone, :func:`shape_seed` with seed 0) and
    ``part_keys`` (default: each slot's part index in the record, ``order``).
    ``keep_stored_points``: ``points`` keeps every stored point (metrics); False makes it the
    model's subset before jitter (training losses, cheaper).
    """
    key = shape_seed(0, a.shape_id) if seed_key is None else seed_key
    model_in = model_inputs(a.points[order], inputs, key, order if part_keys is None else part_keys)
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    contacts = a.contacts.copy()
    if len(contacts):
        contacts[:, 0] = inv[contacts[:, 0].astype(np.int64)]
        contacts[:, 1] = inv[contacts[:, 1].astype(np.int64)]
    return Sample(
        points=a.points[order] if keep_stored_points else model_in.subset,
        input_points=model_in.points,
        input_geo_ids=model_in.geo_ids,
        poses=a.poses[order],
        geo_ids=renumber_first_appearance(a.geo_ids[order]),
        sym=a.sym[order],
        contacts=contacts,
        order=order,
        index=index,
        shape_id=a.shape_id,
        category=a.category,
    )


class AssemblyDataset(Dataset):
    """Shapes of one split of a packed dataset, each with its parts in an assembly order.

    store: an opened dataset; split: split name or None for all shapes; order: an order pattern of
    :mod:`spaformer.data.orders`; categories: keep only these categories (None: all); num_parts:
    keep only shapes with ``lo <= parts <= hi`` (inclusive; None: all); inputs: how the model's
    points are drawn (:mod:`spaformer.data.inputs`); merge: part-merging augmentation
    (:mod:`spaformer.data.augment`); keep_stored_points: see :func:`to_sequence`.

    Random draws depend only on (seed, shape id) and, for resampling and merging, the epoch set by
    :meth:`set_epoch`, so a resumed run sees the same data as an uninterrupted one.
    """

    def __init__(
        self,
        store: AssemblyStore,
        split: str | None = None,
        order: str = DEFAULT_ORDER,
        seed: int = 0,
        categories: Sequence[str] | None = None,
        num_parts: tuple[int, int] | None = None,
        inputs: InputConfig = ALL_POINTS,
        merge: MergeConfig = NO_MERGE,
        keep_stored_points: bool = True,
    ):
        if order not in ORDER_PATTERNS:
            raise ValueError(f"unknown order pattern {order!r}; choose from {', '.join(ORDER_PATTERNS)}")
        if merge.probability > 0 and order == "given":
            raise ValueError("part merging cannot keep a stored ('given') order: it names the original "
                             "parts; use a computed order pattern")
        self.store, self.order, self.seed = store, order, seed
        self.inputs, self.merge, self.keep_stored_points = inputs, merge, keep_stored_points
        self.epoch = 0
        idx = store.split(split) if split is not None else np.arange(len(store))
        if categories:
            wanted = set(categories)
            unknown = wanted - set(store.categories)
            if unknown:
                raise ValueError(f"{store.root}: no shapes of categor{'y' if len(unknown) == 1 else 'ies'} "
                                 f"{', '.join(sorted(unknown))} "
                                 f"(has: {', '.join(sorted(set(store.categories)))})")
            idx = np.asarray([i for i in idx if store.categories[i] in wanted], dtype=np.int64)
        if num_parts is not None:
            counts = store.part_counts[idx]
            idx = idx[(counts >= num_parts[0]) & (counts <= num_parts[1])]
        self.indices = idx

    def __len__(self) -> int:
        return len(self.indices)

    def set_epoch(self, epoch: int) -> None:
        """The epoch whose fresh point subsets and merges :meth:`__getitem__` draws."""
        self.epoch = int(epoch)

    def __getitem__(self, i: int) -> Sample:
        index = int(self.indices[i])
        a = self.store[index]
        if self.merge.probability > 0:
            merge_rng = np.random.default_rng(shape_seed(self.seed, a.shape_id, self.epoch) + [1])
            if merge_rng.random() < self.merge.probability:
                a = merge_touching_parts(a, merge_rng, self.merge.max_members)
        epoch = self.epoch if self.inputs.resample else None
        return to_sequence(a, assembly_order(a, self.order, self.seed), index, self.inputs,
                           shape_seed(self.seed, a.shape_id, epoch), keep_stored_points=self.keep_stored_points)


def collate(samples: Sequence[Sample]) -> AssemblyBatch:
    """Pack samples into one :class:`AssemblyBatch` (no padding)."""
    if len(samples) == 0:
        raise ValueError("collate: no samples to pack")
    counts = [len(s.points) for s in samples]
    ccounts = [len(s.contacts) for s in samples]
    return AssemblyBatch(
        points=torch.from_numpy(np.concatenate([s.points for s in samples])),
        input_points=torch.from_numpy(np.concatenate([s.input_points for s in samples])),
        input_geo_ids=torch.from_numpy(np.concatenate([s.input_geo_ids for s in samples]).astype(np.int64)),
        poses=torch.from_numpy(np.concatenate([s.poses for s in samples])),
        geo_ids=torch.from_numpy(np.concatenate([s.geo_ids for s in samples]).astype(np.int64)),
        sym=torch.from_numpy(np.concatenate([s.sym for s in samples])),
        part_offsets=torch.from_numpy(np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)),
        contacts=torch.from_numpy(np.concatenate([s.contacts for s in samples]).reshape(-1, 5)),
        contact_offsets=torch.from_numpy(np.concatenate([[0], np.cumsum(ccounts)]).astype(np.int64)),
        orders=torch.from_numpy(np.concatenate([s.order for s in samples]).astype(np.int64)),
        indices=torch.tensor([s.index for s in samples], dtype=torch.long),
        shape_ids=[s.shape_id for s in samples],
        categories=[s.category for s in samples],
    )
