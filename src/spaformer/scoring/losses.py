"""The training loss of the paper (eq. 5-9), over real parts only, after group matching.

For predicted poses ``[t_s, q_s]`` of the slots of a packed batch and GT poses ``[t*, q*]``
re-assigned by the matching (``gt = batch.poses[perm]``), with canonical part points ``p_s``
(N points each):

- ``translation = mean over all parts of the batch of |t_s - t*_s|^2`` (the squared error summed
  over x, y, z; eq. 5);
- ``rotation = mean over all parts of CD(R(q_s) p_s, R(q*_s) p_s)`` (eq. 7; rotation only);
- ``shape = mean over shapes of CD(S_b, S*_b)`` with ``S_b`` the union of shape b's parts posed
  by the prediction and ``S*_b`` by the GT (eq. 8), real points only;
- ``total = w_t translation + w_r rotation + w_s shape`` (eq. 9), weights (1, 10, 1) by default.

CD is the chamfer of :mod:`spaformer.geometry.chamfer` (squared distances, mean per direction,
both directions summed). The paper writes eq. 5 and 7 as sums over a shape's parts; we average
over parts instead so that the loss scale does not grow with part counts. Because the batch is
packed, no term sees a padded part or point: adding, removing or reordering other shapes of the
batch changes a term only through which parts and shapes it averages over (the per-part and
per-shape values are unchanged), and the value never depends on any padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.geometry.chamfer import chamfer_batched, chamfer_packed
from spaformer.geometry.rotation import apply_pose, quat_rotate
from spaformer.scoring.matching import DEFAULT_MATCH_POINTS, check_matching, match_within_groups


def assembled_shape_chamfer(pred: Tensor, gt: Tensor, points: Tensor, part_offsets: Tensor,
                            workers: int = 1) -> Tensor:
    """Differentiable chamfer between each shape's parts posed by ``pred`` and by ``gt``: (B,).

    pred, gt: (T, 7) ``[t, q]``; points: (T, N, 3) canonical; part_offsets: (B+1,). Shape b's clouds
    are the unions of its P_b posed parts (P_b * N points each); gradients flow to ``pred`` (and
    ``gt``) through every point's nearest neighbour. The metric's exact, gradient-free twin is
    :func:`spaformer.scoring.metrics.shape_chamfer`; both give the same values.
    """
    n = points.shape[1]
    x = apply_pose(pred, points).reshape(-1, 3)
    y = apply_pose(gt, points).reshape(-1, 3)
    offsets = part_offsets.to(points.device) * n
    return chamfer_packed(x, offsets, y, offsets, workers)


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss terms (the paper's lambda_t, lambda_r, lambda_s)."""

    translation: float = 1.0
    rotation: float = 10.0
    shape: float = 1.0


def assembly_loss(
    pred: Tensor,
    batch: AssemblyBatch,
    weights: LossWeights = LossWeights(),
    matched: bool = True,
    perm: Tensor | None = None,
    match_points: int | None = DEFAULT_MATCH_POINTS,
    seed: int = 0,
    workers: int = 1,
) -> dict[str, Tensor]:
    """The loss terms of predicted poses ``pred`` (T, 7) ``[t, q]`` for the slots of ``batch``.

    matched: match within groups first (no gradient; :func:`match_within_groups` with
    ``match_points``/``seed``) unless ``perm`` (T,) is given; ``matched=False`` compares every slot
    with its own GT. Returns scalar tensors ``translation``, ``rotation``, ``shape`` and ``total``,
    differentiable w.r.t. ``pred`` (computed in float32; the quaternion need not be unit).
    """
    t = batch.num_parts
    if t == 0:
        raise ValueError("the loss of an empty batch is undefined (the batch has no parts)")
    if pred.ndim != 2 or pred.shape != (t, 7):
        raise ValueError(f"pred must have shape ({t}, 7) for a batch of {t} parts, got {tuple(pred.shape)}")
    pred = pred.float()
    if perm is None and matched:
        perm = match_within_groups(pred, batch, match_points, seed, workers)
    if perm is not None:
        check_matching(perm, batch)
        gt = batch.poses[perm.to(batch.poses.device).long()]
    else:
        gt = batch.poses
    gt = gt.to(pred.device, torch.float32)
    points = batch.points.to(pred.device, torch.float32)
    translation = (pred[:, :3] - gt[:, :3]).square().sum(-1).mean()
    rotation = chamfer_batched(quat_rotate(pred[:, 3:], points), quat_rotate(gt[:, 3:], points),
                               workers=workers).mean()
    shape = assembled_shape_chamfer(pred, gt, points, batch.part_offsets.to(pred.device), workers).mean()
    total = weights.translation * translation + weights.rotation * rotation + weights.shape * shape
    return {"translation": translation, "rotation": rotation, "shape": shape, "total": total}
