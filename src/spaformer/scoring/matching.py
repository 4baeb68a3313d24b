"""Hungarian matching of predicted parts to GT parts within geometric groups (DESIGN sections 6-7).

Parts of one geometric group (same box size, same label) are interchangeable: a prediction that
puts leg 1 where leg 2 belongs and leg 2 where leg 1 belongs is a correct chair. So before every
loss and metric, within every group of 2+ members of a shape (group id 0 included; the published
code skips group 0), the predicted slots are assigned to the group's GT slots by the Hungarian
algorithm on the cost ``C[s, a] = CD(pred_s(p_s), gt_a(p_s))``: the chamfer distance between slot
``s``'s canonical points under its predicted pose and under the GT pose of slot ``a`` (assembled
frame), i.e. exactly the part chamfer that PA thresholds once ``s`` plays ``a`` (parts of one
group have the same shape up to sampling). So the matching minimises the sum of the part
chamfers of the group. It has no gradient and is deterministic: it uses one fixed subset of
point indices, chosen by a seed, for every part (or all points).

A matching is returned as ``perm`` (T,) long over the packed slots of an
:class:`~spaformer.data.batch.AssemblyBatch`: ``perm[s]`` is the slot whose GT pose slot ``s`` is
compared with. It is a permutation within every group and the identity outside groups of 2+
members, so ``batch.poses[perm]`` are the matched GT poses.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.geometry.rigid_chamfer import canonical_trees, rigid_copy_chamfer

DEFAULT_MATCH_POINTS = 100


@dataclass(frozen=True)
class GroupLayout:
    """The groups of 2+ members of a batch, their slots stored contiguously.

    members: (M,) long global slots, group after group (shape order, then group id), each group's
    slots ascending; offsets: (G+1,) long, group g is ``members[offsets[g]:offsets[g+1]]``.
    """

    members: Tensor
    offsets: Tensor

    @property
    def num_groups(self) -> int:
        return len(self.offsets) - 1

    @property
    def sizes(self) -> Tensor:
        """Members per group (G,) long."""
        return self.offsets[1:] - self.offsets[:-1]


def multi_member_groups(batch: AssemblyBatch) -> GroupLayout:
    """The geometric groups with 2+ members of every shape of ``batch`` (group id 0 included)."""
    geo = batch.geo_ids.to(torch.long).cpu()
    shape = batch.shape_index.cpu()
    if len(geo) == 0:
        return GroupLayout(torch.zeros(0, dtype=torch.long), torch.zeros(1, dtype=torch.long))
    if int(geo.min()) < 0:
        raise ValueError(f"geo_ids must be >= 0, got {int(geo.min())}")
    key = shape * (int(geo.max()) + 1) + geo
    order = torch.argsort(key, stable=True)  # slots grouped by key, ascending within a group
    _, counts = torch.unique_consecutive(key[order], return_counts=True)
    starts = torch.cumsum(counts, 0) - counts
    keep = counts >= 2
    sizes = counts[keep]
    member_starts = starts[keep]
    # Gather the members of the kept groups: for group g, positions starts[g] .. starts[g]+size-1.
    group_of = torch.repeat_interleave(torch.arange(len(sizes)), sizes)
    offsets = torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum(sizes, 0)])
    within = torch.arange(int(offsets[-1])) - offsets[:-1][group_of]
    members = order[member_starts[group_of] + within]
    return GroupLayout(members, offsets)


def point_subset(num_available: int, num_points: int | None, seed: int) -> Tensor | None:
    """Fixed indices (n,) long of the points used for matching, ascending; None means all points.

    The same ``seed`` gives the same subset on every call (a ``torch.Generator`` seeded with it).
    """
    if num_points is None or num_points >= num_available:
        return None
    if num_points < 1:
        raise ValueError(f"num_points must be >= 1 or None (all points), got {num_points}")
    gen = torch.Generator().manual_seed(seed)
    return torch.sort(torch.randperm(num_available, generator=gen)[:num_points]).values


def group_cost_matrices(
    pred: Tensor, batch: AssemblyBatch, layout: GroupLayout, num_points: int | None, seed: int,
    workers: int = 1,
) -> Tensor:
    """All groups' cost matrices, flattened group after group: (sum_g n_g^2,) float.

    Group g's block, reshaped (n_g, n_g), holds ``C[i, j] = CD(pred_{m_i}(p_{m_i}), gt_{m_j}(p_{m_i}))``
    for its members ``m``: the part chamfer that the metrics compute for slot ``m_i`` if it is
    matched to ``m_j``. Both clouds of a pair are copies of slot ``m_i``'s points, so one KD-tree
    per slot serves its whole row (:func:`spaformer.geometry.rigid_chamfer.rigid_copy_chamfer`).
    """
    sizes = layout.sizes
    if len(sizes) == 0:
        return torch.zeros(0, dtype=torch.float32)
    points = batch.points.detach().cpu()
    subset = point_subset(points.shape[1], num_points, seed)
    if subset is not None:
        points = points[:, subset]
    pair_counts = sizes * sizes
    pair_group = torch.repeat_interleave(torch.arange(len(sizes)), pair_counts)
    pair_start = torch.cumsum(pair_counts, 0) - pair_counts
    r = torch.arange(int(pair_counts.sum())) - pair_start[pair_group]
    n = sizes[pair_group]
    base = layout.offsets[:-1][pair_group]
    rows = layout.members[base + r // n]
    cols = layout.members[base + r % n]
    trees = canonical_trees(points, layout.members.tolist())
    pred_poses = pred.detach().cpu()[rows]
    gt_poses = batch.poses.detach().cpu()[cols]
    return rigid_copy_chamfer(points, pred_poses, gt_poses, rows, workers, trees).chamfer


@torch.no_grad()
def match_within_groups(
    pred: Tensor, batch: AssemblyBatch, num_points: int | None = DEFAULT_MATCH_POINTS, seed: int = 0,
    workers: int = 1,
) -> Tensor:
    """Hungarian matching within every geometric group of 2+ members; see the module docstring.

    pred: (T, 7) predicted poses ``[t, q]`` aligned with the slots of ``batch``. num_points: points
    per part used for the cost (a fixed subset chosen by ``seed``; None: all points). Returns
    ``perm`` (T,) long on ``pred``'s device: slot ``s`` is compared with the GT of slot ``perm[s]``.
    No gradient; deterministic.
    """
    t = batch.num_parts
    if pred.ndim != 2 or pred.shape != (t, 7):
        raise ValueError(f"pred must have shape ({t}, 7) for a batch of {t} parts, got {tuple(pred.shape)}")
    perm = np.arange(t, dtype=np.int64)
    layout = multi_member_groups(batch)
    if layout.num_groups:
        costs = group_cost_matrices(pred, batch, layout, num_points, seed, workers).double().numpy()
        members = layout.members.numpy()
        offsets = layout.offsets.numpy()
        c0 = 0
        for g in range(layout.num_groups):
            m = members[offsets[g]:offsets[g + 1]]
            n = len(m)
            rows, cols = linear_sum_assignment(costs[c0:c0 + n * n].reshape(n, n))
            perm[m[rows]] = m[cols]
            c0 += n * n
    return torch.from_numpy(perm).to(pred.device)


def identity_matching(batch: AssemblyBatch) -> Tensor:
    """The matching that changes nothing: (T,) long ``arange``."""
    return torch.arange(batch.num_parts, device=batch.poses.device)


def check_matching(perm: Tensor, batch: AssemblyBatch) -> None:
    """Raise ValueError unless ``perm`` (T,) is a permutation that keeps every slot in its shape."""
    t = batch.num_parts
    if perm.shape != (t,) or perm.dtype not in (torch.int64, torch.int32):
        raise ValueError(f"matching must be an integer tensor of shape ({t},), got {perm.dtype} "
                         f"{tuple(perm.shape)}")
    p = perm.cpu().long()
    if t and (int(p.min()) < 0 or int(p.max()) >= t or len(torch.unique(p)) != t):
        raise ValueError("matching is not a permutation of the batch's slots")
    shape = batch.shape_index.cpu()
    if not bool((shape[p] == shape).all()):
        raise ValueError("matching moves a slot to another shape")


def inverse_matching(perm: Tensor) -> Tensor:
    """``inv`` (T,) with ``inv[perm[s]] = s``: the slot that plays each GT slot."""
    inv = torch.empty_like(perm)
    inv[perm] = torch.arange(len(perm), device=perm.device, dtype=perm.dtype)
    return inv


def remap_contacts(batch: AssemblyBatch, perm: Tensor) -> Tensor:
    """Contact rows (K, 5) moved to the predicted slots that play their GT parts.

    Row ``[a, b, x]`` (the point ``x`` of GT part a nearest to part b, in a's frame) becomes
    ``[s_a, s_b, x]`` where ``s_a`` is the slot matched to a (``perm[s_a] = a``): the predicted slot
    that plays GT part a carries a's stored contact point (DESIGN section 7).
    """
    contacts = batch.contacts
    if len(contacts) == 0:
        return contacts.clone()
    inv = inverse_matching(perm.to(contacts.device).long())
    base = batch.part_offsets.to(contacts.device)[:-1][batch.contact_shape_index]
    a = contacts[:, 0].long() + base
    b = contacts[:, 1].long() + base
    out = contacts.clone()
    out[:, 0] = (inv[a] - base).to(contacts.dtype)
    out[:, 1] = (inv[b] - base).to(contacts.dtype)
    return out


def apply_matching(batch: AssemblyBatch, perm: Tensor) -> AssemblyBatch:
    """The batch with its GT re-assigned by a matching: what losses and metrics compare against.

    ``poses`` become ``poses[perm]`` (slot s gets the GT pose of the part it plays) and contact
    rows move to the slots that play their parts (:func:`remap_contacts`). Points, groups and
    ``sym`` stay with their slots: they describe the slot's own canonical points. Shape ids,
    categories and offsets are unchanged.
    """
    check_matching(perm, batch)
    perm = perm.to(batch.poses.device).long()
    return replace(batch, poses=batch.poses[perm], contacts=remap_contacts(batch, perm))
