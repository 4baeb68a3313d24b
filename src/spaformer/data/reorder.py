"""Put the parts of every shape of a packed batch into another assembly order.

:func:`reorder_batch` is :func:`spaformer.data.loader.to_sequence` for a batch: slot k of shape b
becomes its old slot ``perms[b][k]``. Per-part fields are gathered, group ids are renumbered by
first appearance in the new order (as the loader numbers them), contact rows point to the new
slots, and ``orders`` keeps naming each slot's source part, so the reordered batch is exactly what
the loader would give for the new order. :func:`unpermute` brings per-slot outputs back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields, replace

import numpy as np
import torch
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.loader import renumber_first_appearance
from spaformer.data.record import validate_order

# Fields that are not one row per part (everything else with T rows is gathered).
_SHAPE_FIELDS = {"part_offsets", "contacts", "contact_offsets", "indices", "shape_ids", "categories"}


def global_permutation(perms: Sequence[np.ndarray], part_offsets: Tensor) -> Tensor:
    """Per-shape local permutations -> one packed gather index (T,) long (new slot -> old slot)."""
    offsets = part_offsets.cpu().numpy()
    if len(perms) != len(offsets) - 1:
        raise ValueError(f"{len(perms)} orders for a batch of {len(offsets) - 1} shapes")
    out = [validate_order(p, int(b - a), f"order of shape {i}") + a
           for i, (p, a, b) in enumerate(zip(perms, offsets[:-1], offsets[1:], strict=True))]
    return torch.from_numpy(np.concatenate(out) if out else np.zeros(0, np.int64)).to(part_offsets.device)


def reorder_batch(batch: AssemblyBatch, perms: Sequence[np.ndarray]) -> AssemblyBatch:
    """The batch with shape b's slot k holding its old slot ``perms[b][k]`` (see module docstring)."""
    gather = global_permutation(perms, batch.part_offsets)
    t = batch.num_parts
    changes: dict[str, object] = {}
    for f in fields(batch):
        value = getattr(batch, f.name)
        if f.name in _SHAPE_FIELDS or not isinstance(value, Tensor) or value.shape[:1] != (t,):
            continue
        changes[f.name] = value[gather]
    for name in [f.name for f in fields(batch) if f.name.endswith("geo_ids") and f.name in changes]:
        ids = changes[name]
        assert isinstance(ids, Tensor)
        renum = [renumber_first_appearance(ids[sl].cpu().numpy()) for sl in batch.shape_slices]
        flat = np.concatenate(renum) if renum else np.zeros(0, np.int64)
        changes[name] = torch.from_numpy(flat).to(ids)
    contacts = batch.contacts.clone()
    if len(contacts):
        inverse = torch.empty_like(gather)
        inverse[gather] = torch.arange(t, device=gather.device)
        start = batch.part_offsets[:-1][batch.contact_shape_index]
        for col in (0, 1):
            old_global = contacts[:, col].long() + start
            contacts[:, col] = (inverse[old_global] - start).to(contacts.dtype)
    changes["contacts"] = contacts
    return replace(batch, **changes)


def unpermute(values: Tensor, perms: Sequence[np.ndarray], part_offsets: Tensor) -> Tensor:
    """Per-slot rows (T, ...) of a batch reordered by ``perms`` -> rows in the original slots."""
    gather = global_permutation(perms, part_offsets).to(values.device)
    out = torch.empty_like(values)
    out[gather] = values
    return out


def input_order(batch: AssemblyBatch) -> list[np.ndarray]:
    """Per shape, the permutation that puts its slots in source part order (``orders`` ascending):
    the order the parts are stored in (a dataset) or were given in (``assemble``)."""
    orders = batch.orders.cpu().numpy()
    return [np.argsort(orders[sl], kind="stable").astype(np.int64) for sl in batch.shape_slices]
