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

A model with K pose hypotheses is trained by :func:`hypothesis_loss`: the same terms for each
shape's best hypothesis (winner takes all), a share of their mean over all, and the
cross-entropy of the model's confidence in them.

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
    translation, rotation, shape = _pose_terms(pred, batch, perm, workers)
    translation, rotation, shape = translation.mean(), rotation.mean(), shape.mean()
    total = weights.translation * translation + weights.rotation * rotation + weights.shape * shape
    return {"translation": translation, "rotation": rotation, "shape": shape, "total": total}


def _pose_terms(pred: Tensor, batch: AssemblyBatch, perm: Tensor | None, workers: int) -> tuple[Tensor, Tensor, Tensor]:
    """The unreduced terms of ``pred`` (T, 7) float32 against the GT re-assigned by ``perm`` (T,)
    (None: each slot's own): translation (T,) and rotation (T,) per part, shape (B,) per shape."""
    if perm is not None:
        check_matching(perm, batch)
        gt = batch.poses[perm.to(batch.poses.device).long()]
    else:
        gt = batch.poses
    gt = gt.to(pred.device, torch.float32)
    points = batch.points.to(pred.device, torch.float32)
    translation = (pred[:, :3] - gt[:, :3]).square().sum(-1)
    rotation = chamfer_batched(quat_rotate(pred[:, 3:], points), quat_rotate(gt[:, 3:], points), workers=workers)
    shape = assembled_shape_chamfer(pred, gt, points, batch.part_offsets.to(pred.device), workers)
    return translation, rotation, shape


def hypothesis_loss(
    out: Tensor,
    batch: AssemblyBatch,
    weights: LossWeights = LossWeights(),
    relax: float = 0.05,
    confidence: float = 0.1,
    match_points: int | None = DEFAULT_MATCH_POINTS,
    seed: int = 0,
    workers: int = 1,
) -> dict[str, Tensor]:
    """The winner-takes-all loss of K pose hypotheses (:mod:`spaformer.models.pose_hypotheses`).

    out: (T, K, 8) per part and hypothesis the pose ``[t, q]`` and a confidence logit. Each
    hypothesis k is matched within groups on its own and scored per shape as the loss above
    scores a prediction: ``L_k(b) = w_t mean_b |t - t*|^2 + w_r mean_b CD_rot + w_s CD_shape(b)``
    (means over shape b's parts). The winner of shape b is ``argmin_k L_k(b)`` (no gradient).
    Every term (translation, rotation, shape) is ``(1 - relax)`` times the term of the winners
    (the part and shape means of the loss above, each shape by its own winner) plus ``relax``
    times its mean over the K hypotheses, so a head that never wins still learns. ``confidence``
    weighs the cross-entropy of the shapes' logits (the mean of their parts', (B, K)) against
    their winners. Returns ``translation``, ``rotation``, ``shape``, ``confidence`` (the
    cross-entropy) and ``total``; with K = 1 and ``relax`` 0 the first three and ``total`` equal
    :func:`assembly_loss` of the one hypothesis (the cross-entropy of one class is 0).
    """
    t = batch.num_parts
    if t == 0:
        raise ValueError("the loss of an empty batch is undefined (the batch has no parts)")
    if out.ndim != 3 or out.shape[0] != t or out.shape[2] != 8:
        raise ValueError(f"out must have shape ({t}, K, 8) for a batch of {t} parts, got {tuple(out.shape)}")
    if not 0 <= relax <= 1:
        raise ValueError(f"relax must be in [0, 1], got {relax!r}")
    out = out.float()
    owner = batch.shape_index.to(out.device)  # (T,) the shape of every part
    counts = batch.part_counts.to(out.device, torch.float32)

    def shape_mean(x: Tensor) -> Tensor:  # (T, ...) -> (B, ...): the mean over each shape's parts
        return torch.zeros((batch.batch_size, *x.shape[1:]), device=x.device).index_add_(0, owner, x) \
            / counts.view(-1, *([1] * (x.ndim - 1)))

    terms = [_pose_terms(out[:, k, :7], batch, match_within_groups(out[:, k, :7], batch, match_points, seed, workers),
                         workers) for k in range(out.shape[1])]
    translation, rotation, shape = (torch.stack(z, dim=1) for z in zip(*terms, strict=True))  # (T,K) (T,K) (B,K)
    with torch.no_grad():
        per_shape = shape_mean(weights.translation * translation + weights.rotation * rotation) \
            + weights.shape * shape
        winner = per_shape.argmin(1)  # (B,)
    wins = winner[owner][:, None]

    def mixed(x: Tensor, winners: Tensor) -> Tensor:
        return (1 - relax) * x.gather(1, winners).mean() + relax * x.mean()

    translation, rotation, shape = mixed(translation, wins), mixed(rotation, wins), mixed(shape, winner[:, None])
    cross_entropy = torch.nn.functional.cross_entropy(shape_mean(out[:, :, 7]), winner)
    total = weights.translation * translation + weights.rotation * rotation + weights.shape * shape \
        + confidence * cross_entropy
    return {"translation": translation, "rotation": rotation, "shape": shape, "confidence": cross_entropy,
            "total": total}
