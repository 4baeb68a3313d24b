"""The order predictor: an assembly order from the parts alone, in a pose model's training pattern.

SPAFormer is conditioned on an assembly order (``diagonal``, ``top_to_bottom``, ...) that the
patterns of :mod:`spaformer.data.orders` compute from the *assembled* ground truth, which a user
does not have. This model predicts that order from what ``spaformer assemble`` has: each part's
model input points (``input_points`` (T, n, 3), canonical frames), their box extents and how many
parts of its shape share its geometry (the size of its ``input_geo_ids`` group, geometry alone; see
:mod:`spaformer.data.inputs`). No pose, no slot position and no group id enters, so in eval mode the model is
permutation-equivariant: reordering the parts reorders the scores and nothing else.

Read top to bottom: a small PointNet over each part's canonical points -> token
``[feature ⊕ extents (3) ⊕ log group size ⊕ one_hot(member rank)]`` -> linear map to d_model -> a
transformer encoder over the parts of a shape *without* any position encoding (a set transformer)
-> one score per part. The predicted order is the parts by descending score (ties by index).

The **member rank** tells identical parts apart, so that a pattern may put other parts between
them (``diagonal`` puts the seat between the back legs and the front legs). Members of a group are
interchangeable, so any numbering is right as long as training and inference agree on its
meaning: in training the members are numbered in the target order (the first leg to be assembled
is member 0), so the model learns "member j of this group comes at ..."; at inference (eval mode)
they are numbered by a key computed from their own points (:func:`content_key`), never by their
position among the inputs, so the predicted order does not depend on the input order.

Training (``spaformer train configs/order/quickstart-diagonal.yaml``) feeds batches whose slots
are in the target pattern's order (slot k = step k), and the loss is the Plackett-Luce
likelihood of that order (ListMLE, :func:`tied_listmle` with no ties: the member ranks already
order each group's members as the target does). Validation (eval mode) reports the tie-aware
Kendall tau and exact-match rate of :mod:`spaformer.scoring.order_metrics` (imported lazily: the
one hook where this model reaches a layer above it); the best checkpoint is the one with the
highest Kendall tau.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from spaformer.data.batch import AssemblyBatch, pad_packed
from spaformer.models.encodings import one_hot_encoding
from spaformer.models.pointnet import PointNetEncoder
from spaformer.models.registry import register_model
from spaformer.models.transformer import TransformerConfig, TransformerEncoder, padding_mask

# Extra token channels besides the PointNet feature: 3 extents + log group size (+ max_parts for
# the member rank's one-hot).
EXTRA_FEATURES = 4


@dataclass(frozen=True)
class OrderPredictorConfig:
    """Sizes of the order predictor (the defaults train in minutes on a CPU)."""

    max_parts: int = 20
    pointnet_widths: tuple[int, ...] = (32, 64, 128)
    feature_dim: int = 128
    d_model: int = 128
    num_layers: int = 3
    num_heads: int = 4
    ffn_dim: int = 256
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.max_parts < 1 or self.feature_dim < 1 or self.d_model < 1:
            raise ValueError("max_parts, feature_dim and d_model must be positive")
        object.__setattr__(self, "pointnet_widths", tuple(int(w) for w in self.pointnet_widths))

    def transformer(self) -> TransformerConfig:
        return TransformerConfig(d_model=self.d_model, num_layers=self.num_layers, num_heads=self.num_heads,
                                 ffn_dim=self.ffn_dim, dropout=self.dropout, norm_first=True, rotary=False)


def part_extents(points: Tensor) -> Tensor:
    """Box extents (T, 3) of packed canonical parts (T, N, 3): max - min along each canonical axis
    (the axes are the principal directions sorted by decreasing extent)."""
    return points.amax(dim=1) - points.amin(dim=1)


def content_key(points: Tensor) -> Tensor:
    """A number per part (T,) float64 from its own points (T, n, 3) alone: ``sum |p|^3``. Equal for
    a part wherever it stands; different for two samplings of one shape (almost surely)."""
    return points.double().abs().pow(3).sum(dim=(1, 2))


def member_ranks(same: Tensor, key: Tensor, mask: Tensor) -> Tensor:
    """Rank (B, P) long of every part among the members of its group, by ascending ``key`` (B, P),
    ties by slot: ``rank_k = #{j in k's group: key_j < key_k or (key_j == key_k and j < k)}``."""
    p = key.shape[1]
    idx = torch.arange(p, device=key.device)
    kj, kk = key[:, None, :], key[:, :, None]  # [b, k, j]: key of j, key of k
    before = (kj < kk) | ((kj == kk) & (idx[None, None, :] < idx[None, :, None]))
    return (same & before & mask[:, :, None]).sum(dim=-1)


def same_group(geo_ids: Tensor, part_offsets: Tensor) -> tuple[Tensor, Tensor]:
    """Pairs of parts of one shape in one group: packed ids (T,) -> (B, P, P) bool and mask (B, P)."""
    ids, mask = pad_packed(geo_ids, part_offsets, value=-1)
    same = (ids[:, :, None] == ids[:, None, :]) & mask[:, :, None] & mask[:, None, :]
    return same, mask


def tied_listmle(scores: Tensor, ties: Tensor, mask: Tensor) -> Tensor:
    """Plackett-Luce negative log-likelihood of the slot order with ties, per shape (B,).

    scores: (B, P) (a higher score = earlier); ties: (B, P, P) bool, parts that may swap places
    (the diagonal must be True); mask: (B, P) real parts. Slot k is the target step k. With
    ``R_k`` = real slots >= k and ``A_k`` = slots of ``R_k`` tied with k, the loss is
    ``sum_k [logsumexp_{R_k} s - logsumexp_{A_k} s]``: the probability that the part at step k is
    one of slot k's group, among the parts left. Without ties it is the usual ListMLE.
    """
    b, p = scores.shape
    later = torch.triu(torch.ones(p, p, dtype=torch.bool, device=scores.device))  # [k, j]: j >= k
    remaining = later[None] & mask[:, None, :]
    allowed = remaining & ties
    neg = torch.finfo(scores.dtype).min
    s = scores[:, None, :].expand(b, p, p)
    lse_all = torch.logsumexp(s.masked_fill(~remaining, neg), dim=-1)
    lse_tied = torch.logsumexp(s.masked_fill(~allowed, neg), dim=-1)
    return ((lse_all - lse_tied) * mask).sum(dim=-1)


def orders_from_scores(scores: Tensor, part_offsets: Tensor) -> list[np.ndarray]:
    """Per shape, the predicted order (P_b,) int64 of its slots: descending score, ties by slot."""
    s = scores.detach().double().cpu().numpy()
    offsets = part_offsets.cpu().numpy()
    return [np.argsort(-s[a:b], kind="stable").astype(np.int64) for a, b in zip(offsets[:-1], offsets[1:],
                                                                                 strict=True)]


@register_model("order_predictor", OrderPredictorConfig)
class OrderPredictor(nn.Module):
    """See the module docstring. ``forward(batch)`` -> (T,) scores; ``predict_orders(batch)`` -> the
    order of every shape's slots."""

    selection_metric = "kendall_tau"

    def __init__(self, cfg: OrderPredictorConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = PointNetEncoder(cfg.pointnet_widths, cfg.feature_dim)
        self.proj = nn.Linear(cfg.feature_dim + EXTRA_FEATURES + cfg.max_parts, cfg.d_model)
        self.transformer = TransformerEncoder(cfg.transformer())
        self.head = nn.Sequential(nn.Linear(cfg.d_model, cfg.d_model), nn.ReLU(inplace=True),
                                  nn.Linear(cfg.d_model, 1))

    def _groups(self, batch: AssemblyBatch) -> tuple[Tensor, Tensor]:
        """Same-group pairs (B, P, P) of the geometry-only groups and the mask (B, P)."""
        most = int(batch.part_counts.max()) if batch.batch_size else 0
        if most > self.cfg.max_parts:
            raise ValueError(f"a shape has {most} parts; this order predictor handles at most {self.cfg.max_parts}")
        return same_group(batch.input_geo_ids, batch.part_offsets)

    def forward(self, batch: AssemblyBatch) -> Tensor:
        """Scores (T,) of the packed parts. Training mode numbers the members of a group in slot
        order (the target order), eval mode by :func:`content_key` (see the module docstring)."""
        same, mask = self._groups(batch)
        group_size = same.sum(dim=-1, keepdim=True).clamp(min=1).float()[mask]
        points = batch.input_points
        if self.training:
            key = torch.arange(mask.shape[1], device=mask.device, dtype=torch.float64).expand(mask.shape)
        else:
            key, _ = pad_packed(content_key(points), batch.part_offsets)
        rank = member_ranks(same, key, mask)[mask]
        extra = torch.cat([part_extents(points), group_size.log(),
                           one_hot_encoding(rank, self.cfg.max_parts, "group member rank")], dim=-1)
        tokens = self.proj(torch.cat([self.encoder(points), extra], dim=-1))
        padded, _ = pad_packed(tokens, batch.part_offsets)
        positions = torch.zeros(mask.shape, dtype=torch.long, device=mask.device)  # unused: no rotary
        out = self.transformer(padded, positions, padding_mask(mask))
        return self.head(out).squeeze(-1)[mask]

    def training_loss(self, scores: Tensor, batch: AssemblyBatch) -> dict[str, Tensor]:
        """The ListMLE of the batch's slot order (the target pattern), mean per part. The member
        ranks already order each group's members as the target does, so no pair is tied."""
        _, mask = self._groups(batch)
        padded, _ = pad_packed(scores.float(), batch.part_offsets)
        eye = torch.eye(mask.shape[1], dtype=torch.bool, device=mask.device).expand(mask.shape[0], -1, -1)
        per_shape = tied_listmle(padded, eye, mask)
        return {"total": per_shape.sum() / mask.sum().clamp(min=1)}

    @torch.no_grad()
    def predict_orders(self, batch: AssemblyBatch) -> list[np.ndarray]:
        """The predicted order of each shape's slots (``order[k]`` = the slot assembled at step k)."""
        self.eval()
        return orders_from_scores(self.forward(batch), batch.part_offsets)

    @torch.no_grad()
    def validation_summary(self, batches: Iterable[AssemblyBatch]) -> dict[str, float]:
        """Kendall tau and exact-match rate (%) of the predicted orders against the slot order of
        ``batches`` (which the loader gives in the target pattern)."""
        from spaformer.scoring.order_metrics import OrderRecord, summarize_orders

        records = []
        for batch in batches:
            groups = batch.input_geo_ids.cpu().numpy()
            for b, (order, sl) in enumerate(zip(self.predict_orders(batch), batch.shape_slices, strict=True)):
                records.append(OrderRecord.of(order, np.arange(len(order)), groups[sl], batch.categories[b]))
        overall = summarize_orders(records)["overall"]
        return {key: float(overall[key] or 0.0) for key in ("kendall_tau", "exact_match")}
