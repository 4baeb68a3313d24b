"""What the baselines share: a config base and operations on packed parts (no padding).

All functions take the packed layout of :class:`spaformer.data.batch.AssemblyBatch`: T parts of B
shapes, shape after shape, each shape's parts in assembly order (slot k = the part of step k).

- :class:`BaselineConfig`: the part-encoder sizes and the instance encoding every baseline has.
- :func:`instance_index` / :func:`instance_encoding`: the rank of a part among the parts of its
  geometric group (0, 1, 2, ... in assembly order), the one-hot that DGL and its successors
  append so that identical parts can get different poses.
- :func:`segment_max`, :func:`group_max`: max-pooling over a shape's parts / a group's members.
- :func:`shape_pairs`: every ordered pair of parts of the same shape (the edges of a complete
  graph per shape), so message passing never touches a padded node.
- :func:`run_rnn`: a recurrent layer over each shape's part sequence, padding packed away.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from spaformer.data.batch import AssemblyBatch, pad_packed
from spaformer.models.encodings import one_hot_encoding


@dataclass(frozen=True)
class BaselineConfig:
    """Sizes shared by every baseline.

    max_parts: the most parts per shape (also the instance one-hot's length); pointnet_widths /
    feature_dim: the shared :class:`~spaformer.models.pointnet.PointNetEncoder` (the same default
    sizes as SPAFormer, so that every model sees the same part features); instance_encoding:
    append the within-group instance one-hot (see :func:`instance_encoding`).
    """

    max_parts: int = 20
    pointnet_widths: tuple[int, ...] = (64, 128, 256)
    feature_dim: int = 256
    instance_encoding: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "pointnet_widths", tuple(int(w) for w in self.pointnet_widths))
        if not self.pointnet_widths or min(self.pointnet_widths) < 1:
            raise ValueError(f"{type(self).__name__}.pointnet_widths must be one or more positive layer "
                             f"widths, got {list(self.pointnet_widths)}")
        require_positive(self, "max_parts", "feature_dim")

    @property
    def instance_dim(self) -> int:
        """Width of the instance encoding (0 when it is off)."""
        return self.max_parts if self.instance_encoding else 0


def require_positive(cfg: object, *names: str) -> None:
    """Raise ValueError naming the first of the fields ``names`` of ``cfg`` that is not a positive
    integer."""
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{type(cfg).__name__}.{name} must be a positive integer, got {value!r}")


def check_part_count(batch: AssemblyBatch, max_parts: int) -> None:
    """A clear error when a shape of ``batch`` has more parts than the model was built for."""
    most = int(batch.part_counts.max()) if batch.batch_size else 0
    if most > max_parts:
        raise ValueError(f"a shape has {most} parts; this model handles at most {max_parts} "
                         f"(model.max_parts)")


def group_index(batch: AssemblyBatch) -> tuple[Tensor, int]:
    """Dense id (T,) long of every slot's (shape, input group), and the number of groups G.

    Ids are numbered in order of (shape, group id); a singleton part is a group of its own.
    """
    if batch.num_parts == 0:
        return torch.zeros(0, dtype=torch.long, device=batch.input_points.device), 0
    geo = batch.input_geo_ids.to(batch.input_points.device).long()
    key = batch.shape_index * (int(geo.max()) + 1) + geo
    _, inverse = torch.unique(key, return_inverse=True)
    return inverse, int(inverse.max()) + 1


def instance_index(batch: AssemblyBatch) -> Tensor:
    """Rank (T,) long of every slot among the slots of its geometric group, in assembly order.

    Example: one shape with groups [0, 1, 1, 2, 1] -> [0, 0, 1, 0, 2].
    """
    groups, n = group_index(batch)
    order = torch.argsort(groups, stable=True)  # slots of a group stay ascending
    counts = torch.bincount(groups, minlength=n)
    starts = torch.cumsum(counts, 0) - counts
    rank = torch.empty_like(groups)
    rank[order] = torch.arange(len(groups), device=groups.device) - starts[groups[order]]
    return rank


def instance_encoding(batch: AssemblyBatch, size: int) -> Tensor:
    """One-hot (T, size) float of :func:`instance_index`: tells identical parts apart."""
    return one_hot_encoding(instance_index(batch), size, "instance index within a geometric group")


def segment_max(x: Tensor, index: Tensor, size: int) -> Tensor:
    """Max of the rows of ``x`` (T, C) that share an ``index`` (T,) in [0, size) -> (size, C).

    Differentiable (the gradient goes to the maximal entries); a segment without rows is 0.
    """
    out = x.new_zeros(size, x.shape[1])
    return out.scatter_reduce(0, index[:, None].expand_as(x), x, "amax", include_self=False)


def group_max(x: Tensor, batch: AssemblyBatch) -> Tensor:
    """Every slot's row replaced by the max over its geometric group's members. (T, C) -> (T, C)."""
    groups, n = group_index(batch)
    return segment_max(x, groups, n)[groups]


def shape_pairs(part_offsets: Tensor) -> tuple[Tensor, Tensor]:
    """All ordered pairs (i, j) of slots of the same shape, i == j included: (E,) long each, with
    ``E = sum_b n_b^2``; pairs are grouped by i (all j of slot 0, then of slot 1, ...)."""
    counts = part_offsets[1:] - part_offsets[:-1]
    shape = torch.repeat_interleave(torch.arange(len(counts), device=part_offsets.device), counts)
    per_slot = counts[shape]  # (T,) partners of each slot
    i = torch.repeat_interleave(torch.arange(len(shape), device=part_offsets.device), per_slot)
    first = torch.cumsum(per_slot, 0) - per_slot
    j = part_offsets[:-1][shape[i]] + torch.arange(len(i), device=part_offsets.device) - first[i]
    return i, j


def run_rnn(rnn: nn.RNNBase, x: Tensor, part_offsets: Tensor, hx=None) -> tuple[Tensor, Tensor | tuple]:
    """Run a ``batch_first`` recurrent layer over each shape's packed part sequence.

    x: (T, C) in assembly order; part_offsets: (B+1,); hx: the initial state as the layer takes it
    (``(layers * dirs, B, H)``; a pair of them for an LSTM), None for zeros. Returns the outputs
    (T, dirs * H) and the final state, in the layer's layout. Padding is packed away
    (``pack_padded_sequence``), so no step runs on a padded part and a shape's outputs do not
    depend on the other shapes of the batch.
    """
    padded, mask = pad_packed(x, part_offsets)
    lengths = (part_offsets[1:] - part_offsets[:-1]).cpu()
    packed = nn.utils.rnn.pack_padded_sequence(padded, lengths, batch_first=True, enforce_sorted=False)
    out, state = rnn(packed, hx)
    out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=padded.shape[1])
    return out[mask], state


def mlp(*widths: int) -> nn.Sequential:
    """Linear + ReLU layers through ``widths`` (a ReLU after every layer, as in DGL's MLPs)."""
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)
