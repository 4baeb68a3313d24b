"""The training loss (paper eq. 5-9) on hand-made shapes, its reductions, matching and gradient."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from spaformer.data.batch import pad_packed
from spaformer.geometry.chamfer import chamfer_dense
from spaformer.geometry.rotation import apply_pose, quat_rotate
from spaformer.scoring.losses import LossWeights, assembly_loss, hypothesis_loss


def _cube(hm, t=(0.0, 0.0, 0.0), shape_id="cube"):
    return hm.shape([hm.cube_corners()], [hm.pose(t)], shape_id=shape_id)


def test_gt_prediction_has_zero_loss(hm):
    b = hm.batch_of(hm.bench())
    out = assembly_loss(b.poses.clone(), b)
    assert set(out) == {"translation", "rotation", "shape", "total"}
    assert all(v.item() == pytest.approx(0.0, abs=1e-12) for v in out.values())


def test_translation_offset_by_hand(hm):
    # A cube moved by (0.1, 0.2, 0): |dt|^2 = 0.05; no rotation; every corner's nearest GT corner is
    # itself (0.05 away squared), both directions: shape = 0.1. total = 1 * 0.05 + 10 * 0 + 1 * 0.1.
    b = hm.batch_of(_cube(hm))
    pred = hm.poses_tensor([hm.pose((0.1, 0.2, 0.0))])
    out = assembly_loss(pred, b)
    assert out["translation"].item() == pytest.approx(0.05, rel=1e-5)
    assert out["rotation"].item() == pytest.approx(0.0, abs=1e-12)
    assert out["shape"].item() == pytest.approx(0.1, rel=1e-5)
    assert out["total"].item() == pytest.approx(0.15, rel=1e-5)


def test_rotation_by_hand_and_weights(hm):
    # A cube turned 45 degrees about z: rotation CD = shape CD = 2 - sqrt(2) (see test_metrics).
    b = hm.batch_of(_cube(hm))
    pred = hm.poses_tensor([hm.pose(q=hm.quat_about((0, 0, 1), 45))])
    out = assembly_loss(pred, b)
    want = 2 - math.sqrt(2)
    assert out["rotation"].item() == pytest.approx(want, abs=1e-6)
    assert out["shape"].item() == pytest.approx(want, abs=1e-6)
    assert out["total"].item() == pytest.approx(11 * want, abs=1e-5)
    custom = assembly_loss(pred, b, LossWeights(translation=2.0, rotation=0.5, shape=3.0))
    assert custom["total"].item() == pytest.approx(3.5 * want, abs=1e-5)


def test_matching_inside_the_loss(hm):
    s = hm.bench()
    b = hm.batch_of(s)
    pred = hm.swapped_legs(s)
    assert assembly_loss(pred, b)["total"].item() == pytest.approx(0.0, abs=1e-12)
    raw = assembly_loss(pred, b, matched=False)
    # Unmatched, both legs are 0.6 off along x: translation = (0 + 0.36 + 0.36) / 3 parts.
    assert raw["translation"].item() == pytest.approx(0.24, rel=1e-5)
    assert raw["rotation"].item() == pytest.approx(0.0, abs=1e-12)
    given = assembly_loss(pred, b, perm=torch.tensor([0, 2, 1]))
    assert given["total"].item() == pytest.approx(0.0, abs=1e-12)


def test_reductions_are_means_over_parts_and_shapes(hm):
    # Shape A: one cube off by (0.1, 0, 0). Shape B: two cubes, exact. Per-part translation values
    # are 0.01, 0, 0 -> mean over the batch's 3 parts; shape terms 0.02 and 0 -> mean over 2 shapes.
    a = _cube(hm, shape_id="A")
    two = hm.shape([hm.cube_corners()] * 2, [hm.pose((5, 0, 0)), hm.pose((7, 0, 0))], shape_id="B")
    pred_a = hm.poses_tensor([hm.pose((0.1, 0, 0))])
    pred_b = hm.poses_tensor([hm.pose((5, 0, 0)), hm.pose((7, 0, 0))])
    ab = assembly_loss(torch.cat([pred_a, pred_b]), hm.batch_of(a, two))
    ba = assembly_loss(torch.cat([pred_b, pred_a]), hm.batch_of(two, a))
    assert ab["translation"].item() == pytest.approx(0.01 / 3, rel=1e-5)
    assert ab["shape"].item() == pytest.approx(0.02 / 2, rel=1e-5)
    for k in ab:
        assert ab[k].item() == pytest.approx(ba[k].item(), rel=1e-6)


def test_loss_equals_the_masked_padded_formula_whatever_the_padding_holds(hm):
    # The same loss written on a (B, P_max) padded layout with masks, padded slots filled with
    # garbage: the packed loss must agree (it never sees padding).
    rng = np.random.default_rng(0)
    shapes, preds = [], []
    for k, p in enumerate((1, 3, 2)):
        pts = list(rng.uniform(-0.3, 0.3, (p, 6, 3)).astype(np.float32))
        gt = [hm.pose(rng.uniform(-1, 1, 3)) for _ in range(p)]
        shapes.append(hm.shape(pts, gt, shape_id=f"s{k}"))
        preds.append(torch.tensor(np.asarray(gt) + np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 0.2, 4)],
                                  dtype=torch.float32))
    b = hm.batch_of(*shapes)
    pred = torch.cat(preds)
    got = assembly_loss(pred, b, matched=False)
    pp, mask = pad_packed(pred, b.part_offsets, value=float("nan"))
    gp, _ = pad_packed(b.poses, b.part_offsets, value=123.0)
    xp, _ = pad_packed(b.points, b.part_offsets, value=-7.0)
    m = mask.float()
    trans = (((pp[..., :3] - gp[..., :3]) ** 2).sum(-1).nan_to_num() * m).sum() / m.sum()
    rot_each = chamfer_dense(quat_rotate(pp[..., 3:].nan_to_num(1.0), xp), quat_rotate(gp[..., 3:], xp))
    rot = (rot_each.nan_to_num() * m).sum() / m.sum()
    shape_terms = []
    for i in range(len(shapes)):
        real = mask[i]
        x = apply_pose(pp[i][real], xp[i][real]).reshape(-1, 3)
        y = apply_pose(gp[i][real], xp[i][real]).reshape(-1, 3)
        shape_terms.append(chamfer_dense(x, y))
    shp = torch.stack(shape_terms).mean()
    assert got["translation"].item() == pytest.approx(trans.item(), rel=1e-5)
    assert got["rotation"].item() == pytest.approx(rot.item(), rel=1e-4)
    assert got["shape"].item() == pytest.approx(shp.item(), rel=1e-4)


def test_gradient_flows_to_the_prediction(hm):
    b = hm.batch_of(hm.bench())
    pred = b.poses.clone()
    pred[:, :3] += torch.tensor([[0.02, 0.0, 0.0], [0.0, -0.03, 0.0], [0.0, 0.0, 0.01]])
    pred[:, 3:] += 0.05
    pred.requires_grad_(True)
    out = assembly_loss(pred, b, matched=False)
    (g_t,) = torch.autograd.grad(out["translation"], pred, retain_graph=True)
    # d/dt of mean_s |t_s - t*_s|^2 is 2 (t_s - t*_s) / T.
    assert torch.allclose(g_t[:, :3], 2 * (pred[:, :3] - b.poses[:, :3]).detach() / 3, atol=1e-6)
    out["total"].backward()
    assert torch.isfinite(pred.grad).all() and pred.grad[:, 3:].abs().sum() > 0


def test_loss_rejects_bad_inputs(hm):
    b = hm.batch_of(hm.bench())
    with pytest.raises(ValueError, match=r"\(3, 7\)"):
        assembly_loss(torch.zeros(3, 6), b)


def test_shape_term_has_the_gradient_of_its_formula(hm):
    # One part: a unit cube's 8 corners, GT at the origin, predicted 0.1 along x. Every predicted
    # corner's nearest GT corner is its own copy (0.1 < 1/2 the side), in both directions, so
    # shape = 0.1^2 + 0.1^2 = 0.02 and d shape / d t_x = 2 * 2 * 0.1 = 0.4, d / d t_y = d / d t_z = 0.
    b = hm.batch_of(_cube(hm))
    pred = b.poses.clone()
    pred[0, 0] += 0.1
    pred.requires_grad_(True)
    out = assembly_loss(pred, b, matched=False)
    assert out["shape"].item() == pytest.approx(0.02, rel=1e-5)
    (grad,) = torch.autograd.grad(out["shape"], pred)
    assert grad[0, :3].tolist() == pytest.approx([0.4, 0.0, 0.0], abs=1e-5)


def test_shape_term_equals_the_metric_shape_chamfer(hm):
    from spaformer.scoring.metrics import shape_chamfer

    b = hm.batch_of(hm.bench())
    pred = b.poses.clone()
    pred[:, :3] += torch.tensor([[0.2, 0.0, 0.0], [0.0, -0.3, 0.1], [0.05, 0.0, 0.01]])
    loss = assembly_loss(pred, b, matched=False)["shape"]
    metric = shape_chamfer(pred, b.poses, b.points, b.part_offsets).mean()
    assert loss.item() == pytest.approx(metric.item(), rel=1e-5)


def _hypotheses(poses_per_hypothesis: list[torch.Tensor], part_logits: torch.Tensor | None = None) -> torch.Tensor:
    """(T, K, 8) from K pose tensors (T, 7) and part logits (T, K) (zeros when None)."""
    poses = torch.stack(poses_per_hypothesis, dim=1)
    logits = part_logits if part_logits is not None else torch.zeros(poses.shape[:2])
    return torch.cat([poses, logits[..., None]], dim=-1)


def test_hypothesis_loss_by_hand(hm):
    # Two cubes; shape a: hypothesis 0 is its GT, 1 is moved by (0.1, 0.2, 0); shape b the other way
    # round. A moved cube scores translation 0.05 and shape 0.1 (test_translation_offset_by_hand),
    # so the winners are 0 and 1, and each term is relax times its mean over the 4 (part,
    # hypothesis) pairs: translation 0.1 * (0 + 0.05 + 0.05 + 0) / 4 = 0.0025, shape
    # 0.1 * 0.2 / 4 = 0.005. Equal logits: the cross-entropy is log 2.
    b = hm.batch_of(_cube(hm, shape_id="a"), _cube(hm, shape_id="b"))
    gt = b.poses.clone()
    moved = hm.poses_tensor([hm.pose((0.1, 0.2, 0.0))] * 2)
    out = _hypotheses([torch.stack([gt[0], moved[1]]), torch.stack([moved[0], gt[1]])])
    loss = hypothesis_loss(out, b, relax=0.1, confidence=0.5)
    assert set(loss) == {"translation", "rotation", "shape", "confidence", "total"}
    assert loss["translation"].item() == pytest.approx(0.0025, rel=1e-5)
    assert loss["rotation"].item() == pytest.approx(0.0, abs=1e-12)
    assert loss["shape"].item() == pytest.approx(0.005, rel=1e-5)
    assert loss["confidence"].item() == pytest.approx(math.log(2), rel=1e-6)
    assert loss["total"].item() == pytest.approx(0.0025 + 0.005 + 0.5 * math.log(2), rel=1e-5)
    # logits (2, 0) on both shapes: right for a (winner 0), wrong for b (winner 1)
    sure = _hypotheses([out[:, 0, :7], out[:, 1, :7]], torch.tensor([[2.0, 0.0], [2.0, 0.0]]))
    ce = (math.log(1 + math.exp(-2)) + math.log(1 + math.exp(2))) / 2
    assert hypothesis_loss(sure, b)["confidence"].item() == pytest.approx(ce, rel=1e-5)


def test_hypothesis_loss_trains_the_loser_only_through_relax(hm):
    b = hm.batch_of(_cube(hm))
    moved = hm.poses_tensor([hm.pose((0.1, 0.2, 0.0))])
    far = hm.poses_tensor([hm.pose((0.3, 0.0, 0.0))])
    for relax in (0.0, 0.2):
        out = _hypotheses([moved[0:1], far[0:1]]).requires_grad_(True)
        hypothesis_loss(out, b, relax=relax)["total"].backward()
        near_grad, far_grad = out.grad[0, 0, :3].norm(), out.grad[0, 1, :3].norm()
        assert near_grad > 0
        assert (far_grad == 0) if relax == 0 else (far_grad > 0)


def test_one_hypothesis_without_relax_is_the_assembly_loss(hm):
    s = hm.bench()
    b = hm.batch_of(s)
    pred = hm.swapped_legs(s).clone()
    pred[:, :3] += torch.tensor([0.05, -0.02, 0.1])
    plain = assembly_loss(pred, b)
    one = hypothesis_loss(_hypotheses([pred]), b, relax=0.0)
    for key in ("translation", "rotation", "shape", "total"):
        assert one[key].item() == pytest.approx(plain[key].item(), rel=1e-6, abs=1e-12)
    assert one["confidence"].item() == pytest.approx(0.0, abs=1e-7)


def test_hypothesis_loss_rejects_bad_inputs(hm):
    b = hm.batch_of(_cube(hm))
    with pytest.raises(ValueError, match=r"out must have shape \(1, K, 8\)"):
        hypothesis_loss(torch.zeros(1, 7), b)
    with pytest.raises(ValueError, match=r"relax must be in \[0, 1\], got 1.5"):
        hypothesis_loss(torch.zeros(1, 2, 8), b, relax=1.5)
