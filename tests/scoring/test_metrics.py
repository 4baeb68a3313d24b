"""The metric protocol on hand-made shapes whose numbers can be derived by hand."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from spaformer.geometry.rotation import quat_multiply, quat_rotate, random_quaternions
from spaformer.scoring.matching import identity_matching, match_within_groups
from spaformer.scoring.metrics import (
    AssemblyMetrics,
    MetricConfig,
    ShapeRecord,
    aggregate,
    contact_connected,
    contact_partner_rows,
    part_chamfer,
    rank_shapes,
    rotation_error_deg,
    shape_chamfer,
    shape_chamfer_paper_compat,
)

TWO_POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=np.float32)


def _one_part(hm, points: np.ndarray, pred_pose: list[float]) -> tuple:
    pts = torch.from_numpy(points)[None]
    return hm.poses_tensor([pred_pose]), hm.poses_tensor([hm.pose()]), pts


# ----------------------------------------------------------------------------- chamfer values by hand

@pytest.mark.parametrize(("shift", "cd", "correct"),
                         [(0.1, 0.02, False), (0.05, 0.005, True), (0.0, 0.0, True)])
def test_two_point_part_chamfer_and_correctness(hm, shift, cd, correct):
    # pred {shift, 1+shift} vs GT {0, 1}: every nearest distance is shift, both directions: 2 shift^2.
    pred, gt, pts = _one_part(hm, TWO_POINTS, hm.pose((shift, 0, 0)))
    value = part_chamfer(pred, gt, pts)
    assert value.item() == pytest.approx(cd, rel=1e-5, abs=1e-9)
    assert bool(value.item() < 0.01) is correct


@pytest.mark.parametrize(("shift_x", "angle_z", "cd", "rot_deg"), [
    (0.0, 90.0, 0.0, 90.0),  # corners map to corners
    (0.0, 45.0, 2 - math.sqrt(2), 45.0),  # every nearest distance: (sqrt2/2 - 1/2)^2 + 1/4
    (1.0, 0.0, 1.0, 0.0),  # half the corners coincide, the other half are 1 away
])
def test_cube_corner_chamfer(hm, shift_x, angle_z, cd, rot_deg):
    pred_pose = hm.pose((shift_x, 0, 0), hm.quat_about((0, 0, 1), angle_z))
    pred, gt, pts = _one_part(hm, hm.cube_corners(), pred_pose)
    assert part_chamfer(pred, gt, pts).item() == pytest.approx(cd, abs=1e-6)
    assert rotation_error_deg(pred[:, 3:], gt[:, 3:]).item() == pytest.approx(rot_deg, abs=1e-3)


def test_shape_chamfer_of_two_single_point_parts(hm):
    # GT shape {0, e_x}; prediction puts both parts at 0: pred->GT mean 0, GT->pred mean (0 + 1) / 2.
    s = hm.shape([[[0, 0, 0]], [[0, 0, 0]]], [hm.pose(), hm.pose((1, 0, 0))])
    b = hm.batch_of(s)
    pred = hm.poses_tensor([hm.pose(), hm.pose()])
    assert shape_chamfer(pred, b.poses, b.points, b.part_offsets).tolist() == pytest.approx([0.5])


# ----------------------------------------------------------------------------- matching inside metrics

@pytest.mark.parametrize("legs_first", [False, True])
def test_swapped_identical_legs_are_correct_only_because_of_matching(hm, legs_first):
    s = hm.bench(legs_first=legs_first)  # legs_first: the legs are group 0, which must be matched too
    b = hm.batch_of(s)
    pred = hm.swapped_legs(s)
    matched = AssemblyMetrics()
    rec = matched.update(b, pred)[0]
    assert (rec.n_correct, rec.n_parts) == (3, 3)
    assert rec.scd == pytest.approx(0.0, abs=1e-12)
    assert (rec.n_connected, rec.n_contacts) == (4, 4)
    legs = [i for i in range(3) if i != (2 if legs_first else 0)]
    assert rec.matching[legs[0]] == legs[1] and rec.matching[legs[1]] == legs[0]
    unmatched = AssemblyMetrics().update(b, pred, perm=identity_matching(b))[0]
    assert (unmatched.n_correct, unmatched.n_parts) == (1, 3)
    summary = matched.compute()["overall"]
    assert (summary["PA"], summary["CA"], summary["SR"], summary["rot_err_deg"]) == (100.0, 100.0, 100.0, 0.0)


def test_paper_compat_scores_contacts_on_slots_before_matching(hm):
    # The compat CA poses leg a's contact point with slot a's prediction, which sits where the other
    # leg belongs: no pair is connected, even with all reflections (the legs are not mirror images).
    s = hm.bench()
    rec = AssemblyMetrics(MetricConfig(paper_compat=True)).update(hm.batch_of(s), hm.swapped_legs(s))[0]
    assert (rec.n_correct, rec.n_connected, rec.n_contacts) == (3, 0, 4)


# ----------------------------------------------------------------------------- contacts and reflections

def _rod_pair(hm, sym_a):
    """Rod a at the origin touching rod b at (1, 0, 0); a predicted turned 180 degrees about y."""
    rod = hm.box_grid((1.0, 0.2, 0.2))
    s = hm.shape([rod, rod], [hm.pose(), hm.pose((1, 0, 0))], geo_ids=[0, 1], sym=[sym_a, [False] * 3],
              contacts=[[0, 1, 0.5, 0, 0], [1, 0, -0.5, 0, 0]])
    pred = hm.poses_tensor([hm.pose(q=(0.0, 0.0, 1.0, 0.0)), hm.pose((1, 0, 0))])
    return hm.batch_of(s), pred


@pytest.mark.parametrize(("sym_a", "connected"), [
    ([False, False, False], False),  # a's contact point turned to (-0.5, 0, 0): 1 away from b's
    ([True, False, False], True),  # its copy reflected along x lands on b's point
    ([False, True, True], False),  # reflections along y or z do not move (0.5, 0, 0) back
])
def test_reflection_flag_changes_contact_accuracy(hm, sym_a, connected):
    b, pred = _rod_pair(hm, sym_a)
    rec = AssemblyMetrics().update(b, pred)[0]
    assert rec.n_correct == 2  # the rod is symmetric: the turned rod occupies the same points
    assert rec.n_connected == (2 if connected else 0)
    compat = AssemblyMetrics(MetricConfig(paper_compat=True)).update(b, pred)[0]
    assert compat.n_connected == 2  # the published code tries every reflection whatever the flags


def test_contact_rows_need_their_reverse(hm):
    s = hm.shape([TWO_POINTS, TWO_POINTS], [hm.pose(), hm.pose((1, 0, 0))], contacts=[[0, 1, 1, 0, 0]],
                 shape_id="lone")
    with pytest.raises(ValueError, match="'lone'.*no reverse row"):
        contact_partner_rows(hm.batch_of(s))


def test_contact_partner_rows_pair_up_across_shapes(hm):
    a, b = hm.bench(shape_id="a"), hm.bench(shape_id="b")
    partner = contact_partner_rows(hm.batch_of(a, b))
    assert partner.tolist() == [1, 0, 3, 2, 5, 4, 7, 6]


# ----------------------------------------------------------------------------- aggregation

def _micro_vs_shape_batch(hm):
    ok = hm.shape([TWO_POINTS], [hm.pose()], shape_id="A", category="X")
    four = hm.shape([TWO_POINTS] * 4, [hm.pose((2 * k, 0, 0)) for k in range(4)], shape_id="B", category="Y")
    pred_a = hm.poses_tensor([hm.pose()])
    # B: part 0 exact, parts 1-3 shifted by 1 along x (part chamfer 0.5 + 0.5 = 1).
    pred_b = hm.poses_tensor([hm.pose((0, 0, 0))] + [hm.pose((2 * k + 1, 0, 0)) for k in range(1, 4)])
    return ok, four, pred_a, pred_b


def test_pa_micro_over_parts_differs_from_mean_of_shapes(hm):
    ok, four, pred_a, pred_b = _micro_vs_shape_batch(hm)
    m = AssemblyMetrics()
    m.update(hm.batch_of(ok, four), torch.cat([pred_a, pred_b]))
    out = m.compute()
    assert out["overall"]["PA"] == pytest.approx(100 * 2 / 5)  # 2 correct parts of 5
    assert out["overall"]["PA_shape"] == pytest.approx((100 + 25) / 2)
    assert out["overall"]["SR"] == pytest.approx(50.0)
    assert out["per_category"]["Y"]["PA"] == pytest.approx(25.0)
    assert out["by_parts"]["<=10"]["shapes"] == 2 and out["by_parts"][">10"]["shapes"] == 0
    assert out["by_parts"][">10"]["PA"] is None
    best, worst = rank_shapes(m.records, 1)
    assert best[0].shape_id == "A" and worst[0].shape_id == "B"


def test_batch_composition_does_not_change_records_or_summary(hm):
    ok, four, pred_a, pred_b = _micro_vs_shape_batch(hm)
    legs = hm.shape([TWO_POINTS, TWO_POINTS], [hm.pose(), hm.pose((0, 1, 0))], geo_ids=[0, 0], shape_id="C")
    pred_l = hm.swapped_legs(legs)
    pairs = ((ok, pred_a), (four, pred_b), (legs, pred_l))
    alone = [AssemblyMetrics().update(hm.batch_of(s), p)[0] for s, p in pairs]
    together = AssemblyMetrics()
    together.update(hm.batch_of(legs, four, ok), torch.cat([pred_l, pred_b, pred_a]))
    by_id = {r.shape_id: r for r in together.records}
    for r in alone:
        t = by_id[r.shape_id]
        assert (t.n_correct, t.n_connected, t.matching) == (r.n_correct, r.n_connected, r.matching)
        assert t.scd == pytest.approx(r.scd, abs=1e-9)
        assert t.part_cd == pytest.approx(r.part_cd, abs=1e-9)
    got, want = aggregate(together.records), aggregate(alone)
    for part in ("overall", "per_category", "by_parts"):
        assert _flat(got[part]) == pytest.approx(_flat(want[part]))


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}/"))
        else:
            out[f"{prefix}{k}"] = -1.0 if v is None else v
    return out


def test_compat_scd_without_padding_equals_ours_and_padding_lowers_it(hm):
    # GT point at (1, 0, 0), predicted at (0.1, 0, 0): ours 0.81 + 0.81. Padded to 2 parts (because
    # a 2-part shape shares the batch), the origin becomes a candidate for the predicted point
    # (0.01 instead of 0.81) and the sum is divided by 2 parts: (0.01 + 0.81) / 2.
    one = hm.shape([[[0, 0, 0]]], [hm.pose((1, 0, 0))], shape_id="one")
    two = hm.shape([[[0, 0, 0]], [[0, 0, 0]]], [hm.pose(), hm.pose((0, 1, 0))], shape_id="two")
    b = hm.batch_of(one, two)
    pred = hm.poses_tensor([hm.pose((0.1, 0, 0)), hm.pose(), hm.pose((0, 1, 0))])
    ours = shape_chamfer(pred, b.poses, b.points, b.part_offsets)
    compat = shape_chamfer_paper_compat(pred, b.poses, b.points, b.part_offsets)
    assert ours.tolist() == pytest.approx([1.62, 0.0], abs=1e-6)
    assert compat.tolist() == pytest.approx([0.41, 0.0], abs=1e-6)
    alone = hm.batch_of(one)
    assert shape_chamfer_paper_compat(pred[:1], alone.poses, alone.points, alone.part_offsets).item() == \
        pytest.approx(1.62, abs=1e-6)


# ----------------------------------------------------------------------------- paper_compat re-derived

def _rot(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def _random_compat_batch(hm, seed: int = 3):
    rng = np.random.default_rng(seed)
    samples, preds = [], []
    for k, p in enumerate((1, 3, 2)):
        pts = rng.uniform(-0.3, 0.3, (p, 5, 3)).astype(np.float32)
        q = random_quaternions(p, torch.Generator().manual_seed(seed + k)).numpy()
        t = rng.uniform(-0.5, 0.5, (p, 3))
        gt = np.concatenate([t, q], 1)
        contacts = []
        for i, j in itertools.combinations(range(p), 2):  # points that coincide at the GT
            xi = rng.uniform(-0.3, 0.3, 3)
            world = _rot(gt[i, 3:]) @ xi + gt[i, :3]
            xj = _rot(gt[j, 3:]).T @ (world - gt[j, :3])
            contacts += [[i, j, *xi], [j, i, *xj]]
        sym = rng.random((p, 3)) < 0.5
        samples.append(hm.shape(list(pts), gt.tolist(), sym=sym.tolist(), contacts=contacts,
                                shape_id=f"r{k}", index=k))
        noise = np.concatenate([rng.normal(0, 0.04, (p, 3)), np.zeros((p, 4))], 1)
        preds.append(torch.tensor(gt + noise, dtype=torch.float32))
    return samples, torch.cat(preds)


def _published_scd(samples, pred: torch.Tensor) -> list[float]:
    """The reference doc's formula: pad to P_max x N, padded GT points at the origin, masked sums
    over real points divided by P_max x N (predicted padded points put far away: not candidates)."""
    p_max = max(len(s.points) for s in samples)
    n = samples[0].points.shape[1]
    out, row = [], 0
    for s in samples:
        p = len(s.points)
        gt_pts = np.zeros((p_max * n, 3))
        pred_pts = np.full((p_max * n, 3), 1e3)
        for i in range(p):
            gt_q = s.poses[i, 3:].astype(np.float64)
            gt_pts[i * n:(i + 1) * n] = s.points[i] @ _rot(gt_q).T + s.poses[i, :3]
            pr = pred[row + i].double().numpy()
            pred_pts[i * n:(i + 1) * n] = s.points[i] @ _rot(pr[3:]).T + pr[:3]
        row += p
        d = ((pred_pts[:, None] - gt_pts[None]) ** 2).sum(-1)
        valid = np.arange(p_max * n) < p * n
        out.append(float((d.min(1) * valid).mean() + (d.min(0) * valid).mean()))
    return out


def _published_ca(samples, pred: torch.Tensor) -> tuple[int, int]:
    """All 8 sign flips of both contact points, posed by the predicted poses of slots i and j."""
    right = total = row = 0
    for s in samples:
        c = s.contacts
        for i, j, *xi in c:
            xj = next(r[2:] for r in c if r[0] == j and r[1] == i)
            pi, pj = pred[row + int(i)].double().numpy(), pred[row + int(j)].double().numpy()
            best = min(
                float(np.sum((_rot(pi[3:]) @ (np.array(xi) * np.array(f1)) + pi[:3]
                              - _rot(pj[3:]) @ (np.array(xj) * np.array(f2)) - pj[:3]) ** 2))
                for f1 in itertools.product((1, -1), repeat=3) for f2 in itertools.product((1, -1), repeat=3))
            right += best < 0.01
            total += 1
        row += len(s.points)
    return right, total


def test_paper_compat_matches_a_rederivation_of_the_published_formulas(hm):
    samples, pred = _random_compat_batch(hm)
    m = AssemblyMetrics(MetricConfig(paper_compat=True))
    recs = m.update(hm.batch_of(*samples), pred)
    assert [r.scd for r in recs] == pytest.approx(_published_scd(samples, pred), rel=1e-4, abs=1e-7)
    right, total = _published_ca(samples, pred)
    assert 0 < right < total  # the example has both connected and unconnected pairs
    assert (sum(r.n_connected for r in recs), sum(r.n_contacts for r in recs)) == (right, total)
    ours = AssemblyMetrics().update(hm.batch_of(*samples), pred)
    for o, c in zip(ours, recs, strict=True):
        assert c.scd <= o.scd + 1e-9  # both SCD quirks can only lower it
        assert c.n_connected >= o.n_connected  # more reflections (no groups here, so no matching)


# ----------------------------------------------------------------------------- properties

@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_part_chamfer_is_invariant_to_a_rigid_motion_of_both_poses(hm, seed):
    gen = torch.Generator().manual_seed(seed)
    pts = torch.rand(3, 16, 3, generator=gen) - 0.5
    pred = torch.cat([torch.rand(3, 3, generator=gen), random_quaternions(3, gen)], 1)
    gt = torch.cat([torch.rand(3, 3, generator=gen), random_quaternions(3, gen)], 1)
    rot = random_quaternions(1, gen)[0]
    shift = torch.rand(3, generator=gen)

    def moved(p):
        t = quat_rotate(rot, p[:, :3][:, None])[:, 0] + shift
        return torch.cat([t, quat_multiply(rot.expand(3, 4), p[:, 3:])], 1)

    before = part_chamfer(pred, gt, pts)
    after = part_chamfer(moved(pred), moved(gt), pts)
    assert torch.allclose(before, after, atol=1e-5)


def test_gt_poses_score_perfectly_and_records_round_trip(hm):
    samples, _ = _random_compat_batch(hm, seed=5)
    b = hm.batch_of(*samples)
    m = AssemblyMetrics()
    m.update(b, b.poses.clone())
    out = m.compute()["overall"]
    assert (out["PA"], out["CA"], out["SR"], out["SCD"]) == (100.0, 100.0, 100.0, 0.0)
    assert out["trans_rmse"] == 0.0 and out["rot_err_deg"] == pytest.approx(0.0, abs=1e-2)
    for r in m.records:
        assert ShapeRecord.from_dict(r.to_dict()) == r


def test_update_rejects_bad_predictions(hm):
    b = hm.batch_of(hm.bench())
    with pytest.raises(ValueError, match=r"shape \(3, 7\)"):
        AssemblyMetrics().update(b, torch.zeros(2, 7))
    bad = b.poses.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        AssemblyMetrics().update(b, bad)


def test_contact_connected_before_matching_uses_own_slots(hm):
    s = hm.bench()
    b = hm.batch_of(s)
    pred = hm.swapped_legs(s)
    assert contact_connected(pred, b, None).tolist() == [False] * 4
    assert contact_connected(pred, b, match_within_groups(pred, b)).tolist() == [True] * 4


@pytest.mark.parametrize(("sym", "axis", "angle", "expected"), [
    ([True, True, False], (0, 0, 1), 180.0, 0.0),  # mirrors across x and y: the half turn about z is a symmetry
    ([True, True, False], (0, 0, 1), 170.0, 10.0),  # 10 degrees from that half turn
    ([True, False, False], (0, 0, 1), 180.0, 180.0),  # one mirror alone makes no proper rotation
    ([True, True, False], (1, 0, 0), 180.0, 180.0),  # the half turn about x needs mirrors across y and z
    ([True, True, True], (0, 1, 0), 180.0, 0.0),
    ([False, False, False], (0, 0, 1), 30.0, 30.0),
])
def test_symmetric_rotation_error(sym, axis, angle, expected):
    from spaformer.geometry.rotation import axis_angle_to_quat
    from spaformer.scoring.metrics import symmetric_rotation_error_deg

    gt_q = axis_angle_to_quat(torch.tensor([[0.0, 1.0, 1.0]]) / math.sqrt(2), torch.tensor([0.7]))
    turn = axis_angle_to_quat(torch.tensor([axis], dtype=torch.float32), torch.tensor([math.radians(angle)]))
    pred_q = quat_multiply(gt_q, turn)  # the GT rotation followed by a turn in the part's own frame
    err = symmetric_rotation_error_deg(pred_q, gt_q, torch.tensor([sym]))
    assert err.item() == pytest.approx(expected, abs=1e-3)
    assert rotation_error_deg(pred_q, gt_q).item() == pytest.approx(angle, abs=1e-3)


def test_summary_reports_the_symmetric_rotation_error(hm):
    # A box part (mirror-symmetric on every axis) turned half-way about z: raw error 180, symmetric 0.
    s = hm.shape([hm.box_grid((2.0, 1.0, 0.5))], [hm.pose()], sym=[[True, True, True]])
    b = hm.batch_of(s)
    pred = hm.poses_tensor([hm.pose((0, 0, 0), hm.quat_about((0, 0, 1), 180.0))])
    m = AssemblyMetrics()
    m.update(b, pred)
    out = m.compute()["overall"]
    assert out["PA"] == 100.0
    assert out["rot_err_deg"] == pytest.approx(180.0, abs=1e-3)
    assert out["rot_err_sym_deg"] == pytest.approx(0.0, abs=1e-3)


def test_translation_spread_by_hand():
    from spaformer.scoring.metrics import translation_spread

    gt = torch.tensor([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 3.0, 0.0]])
    # x drawn to half its spread about the centroid (x* - 1 = -1, 1, 0 -> -0.5, 0.5, 0), y kept
    pred = torch.tensor([[0.5, 0.0, 0.0], [1.5, 0.0, 0.0], [1.0, 3.0, 0.0]])
    out = translation_spread(pred, gt)
    # all three axes: (x 0.5 + y 6) / (x 2 + y 6), y about its mean 1 being -1, -1, 2 in both
    assert out[0] == pytest.approx((6.5 / 8.0) ** 0.5) and out[1] == pytest.approx(0.5)
    assert out[2] == pytest.approx(1.0) and torch.isnan(out[3])  # every part level on z: undefined
    # which part is which does not matter; a rigid shift does not either
    assert torch.allclose(translation_spread(pred[[2, 0, 1]] + 5.0, gt), out, equal_nan=True)
    assert torch.isnan(translation_spread(pred[:1], gt[:1])).all()
