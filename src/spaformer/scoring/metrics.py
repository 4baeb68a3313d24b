"""The metric protocol (DESIGN section 7): the one reference for what every reported number means.

Chamfer distance everywhere is ``CD(X, Y) = mean_x min_y |x-y|^2 + mean_y min_x |x-y|^2``
(:mod:`spaformer.geometry.chamfer`). Before every metric the GT is matched to the prediction
within geometric groups (:mod:`spaformer.scoring.matching`), deterministically.

Per part (slot s, compared with GT slot ``perm[s]``, all points of the part):
- part chamfer ``CD(pred_s(p_s), gt_{perm[s]}(p_s))``; the part is **correct** when it is < 0.01;
- rotation error: geodesic angle in degrees between the predicted and GT rotations, and the same
  up to the part's mirror-pair half turns (:func:`symmetric_rotation_error_deg`);
- translation error: ``|t_s - t*_{perm[s]}|`` in units of the normalised shape.

Per shape: **SCD** ``CD(union of predicted parts, union of GT parts)`` over real points only;
**success** when every part is correct. Per ordered contact pair (a, b) of the GT: **connected**
when the contact points of a and b, carried and posed by the predicted slots that play a and b,
come within squared distance 0.01, trying reflected copies of each point along the axes where its
part's ``sym`` flag is set.

Split-level numbers (:func:`aggregate`): PA = correct parts / parts (micro), CA = connected pairs
/ pairs (micro), SR = successes / shapes, SCD = mean over shapes (x1000 in reports), rotation error
= mean over parts, translation RMSE = sqrt(mean over parts of ``|dt|^2``); also PA_shape, the mean
of per-shape PA (the multi_part_assembly convention). ``paper_compat`` reproduces the published
code's quirks; docs/metrics.md says what each does to the numbers.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.geometry.chamfer import nearest_neighbors
from spaformer.geometry.rigid_chamfer import assembled_chamfer, canonical_trees, rigid_copy_chamfer
from spaformer.geometry.rotation import apply_pose, geodesic_angle, quat_multiply
from spaformer.scoring.matching import (
    DEFAULT_MATCH_POINTS,
    check_matching,
    inverse_matching,
    match_within_groups,
)

PA_THRESHOLD = 0.01
CA_THRESHOLD = 0.01
LARGE_SHAPE_PARTS = 10
SCD_SCALE = 1000.0

# All 8 sign patterns of a reflection along any subset of the three axes: (8, 3).
_SIGNS = torch.tensor(list(itertools.product((1.0, -1.0), repeat=3)))


# ----------------------------------------------------------------------------- pure per-part / shape

def _check_pred(pred: Tensor, batch: AssemblyBatch) -> None:
    t = batch.num_parts
    if not isinstance(pred, Tensor) or pred.shape != (t, 7):
        shape = tuple(pred.shape) if isinstance(pred, Tensor) else type(pred).__name__
        raise ValueError(f"predicted poses must have shape ({t}, 7) for a batch of {t} parts, got {shape}")
    if not bool(torch.isfinite(pred).all()):
        raise ValueError("predicted poses contain NaN or infinite values")


def part_chamfer(pred: Tensor, gt: Tensor, points: Tensor, workers: int = 1) -> Tensor:
    """``CD(pred_s(p_s), gt_s(p_s))`` of every part. pred, gt: (T, 7); points: (T, N, 3) -> (T,) float64.

    Exact (:func:`spaformer.geometry.rigid_chamfer.rigid_copy_chamfer`: one KD-tree per canonical
    part cloud answers both directions)."""
    return rigid_copy_chamfer(points, pred, gt, workers=workers).chamfer


def part_correct(part_cd: Tensor, threshold: float = PA_THRESHOLD) -> Tensor:
    """Whether each part is placed correctly: ``CD < threshold``. (T,) -> (T,) bool."""
    return part_cd < threshold


def shape_chamfer(pred: Tensor, gt: Tensor, points: Tensor, part_offsets: Tensor, workers: int = 1) -> Tensor:
    """SCD of every shape over its real points only (not x1000).

    pred, gt: (T, 7); points: (T, N, 3); part_offsets: (B+1,). Shape b's clouds are its parts posed
    by ``pred`` and by ``gt`` (P_b * N points each). Returns (B,) float64 (exact:
    :func:`spaformer.geometry.rigid_chamfer.assembled_chamfer`).
    """
    return assembled_chamfer(points, pred, gt, part_offsets, workers=workers)


def shape_chamfer_paper_compat(
    pred: Tensor, gt: Tensor, points: Tensor, part_offsets: Tensor, max_parts: int | None = None,
    workers: int = 1,
) -> Tensor:
    """SCD as the published code computes it on a batch padded to ``max_parts`` parts (B,).

    The shapes are padded to P_max = ``max_parts`` (default: the batch's largest shape) parts of N
    points; padded GT points lie at the origin and are candidate nearest neighbours of predicted
    points; the sums run over real points only but are divided by P_max * N::

        SCD_b = [sum_{x in X_b} min_{y in Y_b + {0}} |x-y|^2
                 + sum_{y in Y_b} min_{x in X_b} |x-y|^2] / (P_max N)

    (the origin is a candidate only when P_b < P_max). The predicted padded points, which the
    published code leaves wherever the network put its padded slots, are not candidates.
    """
    n = points.shape[1]
    counts = part_offsets[1:] - part_offsets[:-1]
    p_max = int(counts.max()) if max_parts is None else int(max_parts)
    if p_max < int(counts.max()):
        raise ValueError(f"max_parts={p_max} is smaller than the largest shape ({int(counts.max())} parts)")
    b = len(counts)
    x = apply_pose(pred, points).reshape(-1, 3)
    y_real = apply_pose(gt, points).reshape(-1, 3)
    x_off = part_offsets.to(points.device) * n
    # GT clouds with one origin point appended to every padded shape (one copy suffices as a candidate).
    padded = (counts < p_max).to(torch.long)
    y_counts = counts * n + padded
    y_off = torch.cat([y_counts.new_zeros(1), torch.cumsum(y_counts, 0)])
    y = y_real.new_zeros(int(y_off[-1]), 3)
    real_pos = torch.arange(len(y_real)) + torch.repeat_interleave(y_off[:-1] - x_off[:-1], counts * n)
    y[real_pos] = y_real
    nn_xy = nearest_neighbors(x, x_off, y, y_off, workers)
    nn_yx = nearest_neighbors(y_real, x_off, x, x_off, workers)
    d_xy = (x - y[nn_xy]).square().sum(-1)
    d_yx = (y_real - x[nn_yx]).square().sum(-1)
    seg = torch.repeat_interleave(torch.arange(b), counts * n)
    total = torch.zeros(b, dtype=d_xy.dtype).index_add(0, seg, d_xy).index_add(0, seg, d_yx)
    return total / (p_max * n)


def rotation_error_deg(pred_q: Tensor, gt_q: Tensor) -> Tensor:
    """Geodesic angle in degrees between predicted and GT rotations. (T, 4) x (T, 4) -> (T,)."""
    return torch.rad2deg(geodesic_angle(pred_q, gt_q))


# Half turns about the canonical x, y and z axes as scalar-first quaternions: (3, 4).
_HALF_TURNS = torch.tensor([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def symmetric_rotation_error_deg(pred_q: Tensor, gt_q: Tensor, sym: Tensor) -> Tensor:
    """Rotation error up to the part's own mirror symmetries, in degrees. (T, 4) x (T, 4) x (T, 3) -> (T,).

    A part whose canonical frame has mirror planes across two axes i and j (``sym`` flags) is also
    symmetric under their product, the half turn S_k about the third axis k, so the GT rotation
    ``q*`` and ``q* S_k`` place it identically. The error is the smallest geodesic angle between
    ``pred_q`` and ``q*`` or any such ``q* S_k`` (with all three flags, the half turns about every
    axis). Symmetries the flags do not describe (a cylinder's turns, a square's quarter turns) are
    not taken into account.
    """
    err = rotation_error_deg(pred_q, gt_q)
    flags = sym.bool()
    turns = _HALF_TURNS.to(gt_q.device, gt_q.dtype)
    for k in range(3):
        allowed = flags[:, [i for i in range(3) if i != k]].all(dim=1)
        if bool(allowed.any()):
            turned = rotation_error_deg(pred_q, quat_multiply(gt_q, turns[k].expand_as(gt_q)))
            err = torch.where(allowed, torch.minimum(err, turned), err)
    return err


def translation_error(pred_t: Tensor, gt_t: Tensor) -> Tensor:
    """Euclidean translation error in normalised-shape units. (T, 3) x (T, 3) -> (T,)."""
    return (pred_t - gt_t).norm(dim=-1)


def translation_spread(pred_t: Tensor, gt_t: Tensor) -> Tensor:
    """How far one shape's predicted part positions spread compared with its ground truth's.
    (P, 3) x (P, 3) -> (4,): ``[all, x, y, z]``, each ``sqrt(sum |t - mean t|^2 / sum |t* - mean t*|^2)``
    over the P parts (all three axes, then each alone; y is up). 1 is the ground truth's spread, less
    is a layout drawn together; it does not depend on which part is which (identical parts may be
    swapped). NaN where the ground truth does not spread (one part, or all parts level on an axis).
    """
    pc, gc = pred_t - pred_t.mean(0), gt_t - gt_t.mean(0)
    num = torch.cat([(pc**2).sum().reshape(1), (pc**2).sum(0)])
    den = torch.cat([(gc**2).sum().reshape(1), (gc**2).sum(0)])
    return torch.where(den > 1e-12, (num / den.clamp_min(1e-12)).sqrt(), torch.full_like(den, float("nan")))


def reflected_copies(points: Tensor, sym: Tensor) -> Tensor:
    """The 8 sign-flipped copies of canonical points allowed by per-axis mirror flags.

    points: (K, 3) in their part's canonical frame; sym: (K, 3) bool. Copy c negates the axes of
    sign pattern c that are flagged; patterns that need an unflagged axis give back the point
    unflipped (duplicates, harmless under a minimum). Returns (K, 8, 3).
    """
    signs = _SIGNS.to(points.device, points.dtype)
    eff = torch.where(sym[:, None, :].bool(), signs[None], torch.ones_like(signs)[None])
    return points[:, None, :] * eff


def contact_distance(
    pose_a: Tensor, point_a: Tensor, sym_a: Tensor, pose_b: Tensor, point_b: Tensor, sym_b: Tensor
) -> Tensor:
    """Smallest squared distance between the posed (reflected) contact points of each pair.

    pose_*: (K, 7) the predicted poses of the slots carrying the points; point_*: (K, 3) contact
    points in those parts' canonical frames; sym_*: (K, 3) bool reflection flags. The minimum runs
    over all allowed reflected copies of a times all of b (up to 8 x 8). Returns (K,).
    """
    if len(pose_a) == 0:
        return pose_a.new_zeros(0)
    ca = apply_pose(pose_a, reflected_copies(point_a, sym_a))  # (K, 8, 3)
    cb = apply_pose(pose_b, reflected_copies(point_b, sym_b))
    d = (ca[:, :, None, :] - cb[:, None, :, :]).square().sum(-1)  # (K, 8, 8)
    return d.flatten(1).min(dim=1).values


def contact_partner_rows(batch: AssemblyBatch) -> Tensor:
    """For every contact row (a, b), the index of the row (b, a) of the same shape. (K,) long.

    Raises ValueError naming the shape when a row has no partner (contacts must come in both
    directions, as :func:`spaformer.data.groups.find_contacts` writes them).
    """
    c = batch.contacts
    k = len(c)
    if k == 0:
        return torch.zeros(0, dtype=torch.long)
    t = max(batch.num_parts, 1)
    base = batch.part_offsets[:-1][batch.contact_shape_index]
    a = c[:, 0].long() + base
    b = c[:, 1].long() + base
    key = a * t + b
    sorted_key, order = torch.sort(key)
    want = b * t + a
    pos = torch.searchsorted(sorted_key, want).clamp(max=k - 1)
    found = sorted_key[pos] == want
    if not bool(found.all()):
        r = int(torch.nonzero(~found)[0])
        shape = batch.shape_ids[int(batch.contact_shape_index[r])]
        raise ValueError(f"shape {shape!r}: contact ({int(c[r, 0])}, {int(c[r, 1])}) has no reverse row "
                         f"({int(c[r, 1])}, {int(c[r, 0])})")
    return order[pos]


def contact_connected(
    pred: Tensor, batch: AssemblyBatch, perm: Tensor | None, all_reflections: bool = False,
    threshold: float = CA_THRESHOLD,
) -> Tensor:
    """Whether each ordered GT contact pair (row of ``batch.contacts``) is connected. (K,) bool.

    For row (a, b) with point x_a and its reverse row with point x_b: x_a is posed by the predicted
    pose of the slot that plays a (``inv[a]``, with ``perm[inv[a]] = a``) and x_b by that of the
    slot that plays b; reflected copies use a's and b's own ``sym`` flags (all 8 when
    ``all_reflections``). ``perm`` None uses the slots before matching (a and b themselves).
    """
    c = batch.contacts
    if len(c) == 0:
        return torch.zeros(0, dtype=torch.bool)
    partner = contact_partner_rows(batch)
    base = batch.part_offsets[:-1][batch.contact_shape_index]
    a = c[:, 0].long() + base
    b = c[:, 1].long() + base
    if perm is None:
        slot_a, slot_b = a, b
    else:
        inv = inverse_matching(perm.cpu().long())
        slot_a, slot_b = inv[a], inv[b]
    sym = batch.sym.bool()
    sym_a, sym_b = sym[a], sym[b]
    if all_reflections:
        sym_a = sym_b = torch.ones_like(sym_a)
    pts = c[:, 2:].to(pred.dtype)
    d = contact_distance(pred[slot_a], pts, sym_a, pred[slot_b], pts[partner], sym_b)
    return d < threshold


# ----------------------------------------------------------------------------- records and aggregation

@dataclass(frozen=True)
class MetricConfig:
    """What :class:`AssemblyMetrics` computes.

    pa_threshold / ca_threshold: the part-chamfer and squared contact-distance thresholds.
    match_points / match_seed: the matching's point subset (None: all points).
    paper_compat: reproduce the published code's quirks (SCD over the batch padded to its largest
    shape with padded GT points at the origin; CA with all reflections and the slots before
    matching). large_shape_parts: shapes with more parts than this are "large" (the ">10" split).
    workers: KD-tree threads (-1: all cores).
    """

    pa_threshold: float = PA_THRESHOLD
    ca_threshold: float = CA_THRESHOLD
    match_points: int | None = DEFAULT_MATCH_POINTS
    match_seed: int = 0
    paper_compat: bool = False
    large_shape_parts: int = LARGE_SHAPE_PARTS
    workers: int = 1


@dataclass(frozen=True)
class ShapeRecord:
    """The per-shape results of one evaluated shape (all values unscaled: SCD not x1000, PA in [0, 1]).

    part_cd: per-slot part chamfer (assembly order); matching: per-slot matched GT slot (local).
    """

    index: int
    shape_id: str
    category: str
    n_parts: int
    n_correct: int
    n_contacts: int
    n_connected: int
    scd: float
    rot_err_sum_deg: float
    trans_sq_sum: float
    part_cd: tuple[float, ...] = field(default=())
    matching: tuple[int, ...] = field(default=())
    rot_err_sym_sum_deg: float | None = None

    @property
    def pa(self) -> float:
        return self.n_correct / self.n_parts

    @property
    def ca(self) -> float | None:
        return self.n_connected / self.n_contacts if self.n_contacts else None

    @property
    def success(self) -> bool:
        return self.n_correct == self.n_parts

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["part_cd"], d["matching"] = list(self.part_cd), list(self.matching)
        d.update(pa=self.pa, ca=self.ca, success=self.success)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ShapeRecord:
        names = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in names}
        kw["part_cd"] = tuple(float(v) for v in kw.get("part_cd", ()))
        kw["matching"] = tuple(int(v) for v in kw.get("matching", ()))
        return cls(**kw)


METRIC_KEYS = ("shapes", "parts", "contacts", "SCD", "PA", "CA", "SR", "PA_shape", "rot_err_deg",
               "rot_err_sym_deg", "trans_rmse")
METRIC_UNITS = {
    "SCD": "shape chamfer x1000 (squared distances, normalised shape units)",
    "PA": "% of parts with part chamfer < threshold (micro over parts)",
    "CA": "% of ordered GT contact pairs connected (micro over pairs)",
    "SR": "% of shapes with every part correct",
    "PA_shape": "% mean over shapes of per-shape PA",
    "rot_err_deg": "mean geodesic rotation error over parts, degrees",
    "rot_err_sym_deg": "mean over parts of the rotation error up to the part's mirror-pair half turns, degrees",
    "trans_rmse": "sqrt(mean over parts of |t - t*|^2), normalised shape units",
}


def summarize(records: Sequence[ShapeRecord]) -> dict[str, Any]:
    """Split-level numbers of a set of shape records (see the module docstring); None when empty."""
    shapes = len(records)
    parts = sum(r.n_parts for r in records)
    contacts = sum(r.n_contacts for r in records)
    if shapes == 0:
        return dict.fromkeys(METRIC_KEYS) | {"shapes": 0, "parts": 0, "contacts": 0}
    correct = sum(r.n_correct for r in records)
    return {
        "shapes": shapes,
        "parts": parts,
        "contacts": contacts,
        "SCD": SCD_SCALE * math.fsum(r.scd for r in records) / shapes,
        "PA": 100.0 * correct / parts,
        "CA": 100.0 * sum(r.n_connected for r in records) / contacts if contacts else None,
        "SR": 100.0 * sum(r.success for r in records) / shapes,
        "PA_shape": 100.0 * math.fsum(r.pa for r in records) / shapes,
        "rot_err_deg": math.fsum(r.rot_err_sum_deg for r in records) / parts,
        "rot_err_sym_deg": (None if any(r.rot_err_sym_sum_deg is None for r in records)
                            else math.fsum(r.rot_err_sym_sum_deg for r in records) / parts),
        "trans_rmse": math.sqrt(math.fsum(r.trans_sq_sum for r in records) / parts),
    }


def aggregate(records: Iterable[ShapeRecord], large_shape_parts: int = LARGE_SHAPE_PARTS) -> dict[str, Any]:
    """Overall, per-category and by-size (<= / > ``large_shape_parts`` parts) summaries."""
    recs = list(records)
    cats = sorted({r.category for r in recs})
    k = large_shape_parts
    return {
        "overall": summarize(recs),
        "per_category": {c: summarize([r for r in recs if r.category == c]) for c in cats},
        "by_parts": {
            f"<={k}": summarize([r for r in recs if r.n_parts <= k]),
            f">{k}": summarize([r for r in recs if r.n_parts > k]),
        },
    }


@torch.no_grad()
def score_batch(
    batch: AssemblyBatch, pred: Tensor, config: MetricConfig = MetricConfig(), perm: Tensor | None = None
) -> list[ShapeRecord]:
    """One :class:`ShapeRecord` per shape of ``batch`` under predicted poses ``pred`` (T, 7).

    Matches within groups first unless ``perm`` is given (see :mod:`spaformer.scoring.matching`).
    A pure function: what :class:`AssemblyMetrics` accumulates, safe to run for several batches
    at once (e.g. in threads).
    """
    cfg = config
    batch = batch.to("cpu")
    pred = pred.detach().to("cpu", torch.float32)
    _check_pred(pred, batch)
    if perm is None:
        perm = match_within_groups(pred, batch, cfg.match_points, cfg.match_seed, cfg.workers)
    else:
        check_matching(perm, batch)
        perm = perm.cpu().long()
    gt = batch.poses[perm]
    pts = batch.points
    trees = canonical_trees(pts)  # one KD-tree per canonical part cloud, for part and shape chamfers
    parts = rigid_copy_chamfer(pts, pred, gt, workers=cfg.workers, trees=trees)
    cd = parts.chamfer
    ok = part_correct(cd, cfg.pa_threshold)
    if cfg.paper_compat:
        scd = shape_chamfer_paper_compat(pred, gt, pts, batch.part_offsets, workers=cfg.workers)
        connected = contact_connected(pred, batch, None, all_reflections=True, threshold=cfg.ca_threshold)
    else:
        scd = assembled_chamfer(pts, pred, gt, batch.part_offsets, parts, cfg.workers, trees)
        connected = contact_connected(pred, batch, perm, threshold=cfg.ca_threshold)
    rot = rotation_error_deg(pred[:, 3:], gt[:, 3:]).double()
    rot_sym = symmetric_rotation_error_deg(pred[:, 3:], gt[:, 3:], batch.sym).double()
    tsq = (pred[:, :3] - gt[:, :3]).double().square().sum(-1)
    b = batch.batch_size
    sidx = batch.shape_index
    cidx = batch.contact_shape_index
    n_correct = torch.zeros(b, dtype=torch.long).index_add(0, sidx, ok.long())
    rot_sum = torch.zeros(b, dtype=torch.float64).index_add(0, sidx, rot)
    rot_sym_sum = torch.zeros(b, dtype=torch.float64).index_add(0, sidx, rot_sym)
    tsq_sum = torch.zeros(b, dtype=torch.float64).index_add(0, sidx, tsq)
    n_conn = torch.zeros(b, dtype=torch.long).index_add(0, cidx, connected.long())
    n_cont = batch.contact_offsets[1:] - batch.contact_offsets[:-1]
    slices = batch.shape_slices
    local_perm = (perm - batch.part_offsets[:-1][sidx]).tolist()
    cd_list = cd.double().tolist()
    new = [
        ShapeRecord(
            index=int(batch.indices[i]),
            shape_id=batch.shape_ids[i],
            category=batch.categories[i],
            n_parts=slices[i].stop - slices[i].start,
            n_correct=int(n_correct[i]),
            n_contacts=int(n_cont[i]),
            n_connected=int(n_conn[i]),
            scd=float(scd[i]),
            rot_err_sum_deg=float(rot_sum[i]),
            rot_err_sym_sum_deg=float(rot_sym_sum[i]),
            trans_sq_sum=float(tsq_sum[i]),
            part_cd=tuple(cd_list[slices[i]]),
            matching=tuple(local_perm[slices[i]]),
        )
        for i in range(b)
    ]
    return new


class AssemblyMetrics:
    """Accumulates per-shape records over batches; :meth:`compute` gives the split-level numbers.

    ``update(batch, pred)`` matches (unless a matching is given), scores every shape of the batch
    and keeps one :class:`ShapeRecord` per shape; results do not depend on how shapes are batched
    (except the deliberately batch-dependent SCD of ``paper_compat``).
    """

    def __init__(self, config: MetricConfig = MetricConfig()):
        self.config = config
        self._records: list[ShapeRecord] = []

    @property
    def records(self) -> list[ShapeRecord]:
        return list(self._records)

    def reset(self) -> None:
        self._records.clear()

    def extend(self, records: Iterable[ShapeRecord]) -> None:
        """Add records computed elsewhere (e.g. gathered from other processes)."""
        self._records.extend(records)

    def update(self, batch: AssemblyBatch, pred: Tensor, perm: Tensor | None = None) -> list[ShapeRecord]:
        """Score the shapes of ``batch`` under predicted poses ``pred`` (T, 7); returns their records."""
        new = score_batch(batch, pred, self.config, perm)
        self._records.extend(new)
        return new

    def compute(self) -> dict[str, Any]:
        """``{"overall", "per_category", "by_parts", "config", "units"}`` (see :func:`aggregate`)."""
        out = aggregate(self._records, self.config.large_shape_parts)
        out["config"] = asdict(self.config)
        out["units"] = dict(METRIC_UNITS)
        return out


def rank_shapes(
    records: Sequence[ShapeRecord], n: int, key: str = "pa"
) -> tuple[list[ShapeRecord], list[ShapeRecord]]:
    """The ``n`` best and ``n`` worst shapes by ``key`` ("pa": higher is better, ties by lower SCD;
    "scd": lower is better). Deterministic (final tie-break by shape id)."""
    if key == "pa":
        order = sorted(records, key=lambda r: (-r.pa, r.scd, r.shape_id))
    elif key == "scd":
        order = sorted(records, key=lambda r: (r.scd, -r.pa, r.shape_id))
    else:
        raise ValueError(f"unknown ranking key {key!r}; choose 'pa' or 'scd'")
    worst = order[::-1][:n]
    return order[:n], worst

