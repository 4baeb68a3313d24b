"""The batch that flows from the loader to models, losses and metrics.

Parts are **packed**: the real parts of all shapes of a batch, shape after shape, each shape's
parts in assembly order (slot k of a shape is the part assembled at step k). Nothing is padded;
models that need a (B, P_max, ...) layout call :func:`pad_packed` and get a mask.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch
from torch import Tensor


@dataclass
class AssemblyBatch:
    """A batch of B shapes with T parts in all (packed, in assembly order).

    points: (T, N, 3) canonical part points (the benchmark's: losses and metrics use them);
    input_points: (T, n, 3) what the model reads of each part and input_geo_ids: (T,) long the
    geometry-only groups the model reads (both from :mod:`spaformer.data.inputs`, never labels);
    poses: (T, 7) GT poses ``[t, q]``;
    geo_ids: (T,) long the benchmark's geometric group (matching, metrics), numbered per shape by
    first appearance in assembly order;
    sym: (T, 3) bool; part_offsets: (B+1,) long; contacts: (K, 5) float ``[i, j, x, y, z]`` with
    i, j slots local to the shape; contact_offsets: (B+1,) long; orders: (T,) long, the source part
    index of each slot; indices: (B,) long dataset indices; shape_ids, categories: B strings.
    """

    points: Tensor
    input_points: Tensor
    input_geo_ids: Tensor
    poses: Tensor
    geo_ids: Tensor
    sym: Tensor
    part_offsets: Tensor
    contacts: Tensor
    contact_offsets: Tensor
    orders: Tensor
    indices: Tensor
    shape_ids: list[str]
    categories: list[str]

    @property
    def batch_size(self) -> int:
        return len(self.shape_ids)

    @property
    def num_parts(self) -> int:
        return int(self.points.shape[0])

    @property
    def part_counts(self) -> Tensor:
        """Parts per shape (B,) long."""
        return self.part_offsets[1:] - self.part_offsets[:-1]

    @property
    def shape_slices(self) -> list[slice]:
        """Per shape, its slots' slice of every per-slot tensor: ``points[batch.shape_slices[b]]``."""
        offsets = self.part_offsets.tolist()
        return [slice(a, b) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]

    @property
    def shape_index(self) -> Tensor:
        """Shape of every slot (T,) long."""
        return torch.repeat_interleave(torch.arange(self.batch_size, device=self.points.device),
                                       self.part_counts)

    @property
    def position(self) -> Tensor:
        """Step of every slot in its shape's assembly order (T,) long."""
        starts = self.part_offsets[:-1][self.shape_index]
        return torch.arange(self.num_parts, device=self.points.device) - starts

    @property
    def contact_shape_index(self) -> Tensor:
        """Shape of every contact row (K,) long."""
        counts = self.contact_offsets[1:] - self.contact_offsets[:-1]
        return torch.repeat_interleave(torch.arange(self.batch_size, device=self.contacts.device), counts)

    def to(self, device: torch.device | str) -> AssemblyBatch:
        changes = {f.name: getattr(self, f.name).to(device) for f in fields(self)
                   if isinstance(getattr(self, f.name), Tensor)}
        return replace(self, **changes)


def pad_packed(
    x: Tensor, offsets: Tensor, max_len: int | None = None, value: float = 0.0
) -> tuple[Tensor, Tensor]:
    """Packed rows (T, ...) with ``offsets`` (B+1,) -> padded (B, P_max, ...) and mask (B, P_max) bool.

    ``mask`` is True at real entries. ``max_len`` defaults to the largest count.
    """
    counts = offsets[1:] - offsets[:-1]
    b = len(counts)
    longest = int(counts.max()) if b else 0
    p = longest if max_len is None else int(max_len)
    if p < longest:
        raise ValueError(f"pad_packed: max_len {p} is shorter than the longest entry ({longest})")
    if int(offsets[-1]) != x.shape[0]:
        raise ValueError(f"pad_packed: offsets end at {int(offsets[-1])} but x has {x.shape[0]} rows")
    out = x.new_full((b, p, *x.shape[1:]), value)
    shape_idx = torch.repeat_interleave(torch.arange(b, device=x.device), counts)
    pos = torch.arange(x.shape[0], device=x.device) - offsets[:-1][shape_idx]
    out[shape_idx, pos] = x
    mask = torch.arange(p, device=x.device)[None, :] < counts[:, None]
    return out, mask


def unpad(x: Tensor, mask: Tensor) -> Tensor:
    """Inverse of :func:`pad_packed`: (B, P_max, ...) with mask (B, P_max) -> packed (T, ...)."""
    return x[mask]
