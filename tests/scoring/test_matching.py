"""Hungarian matching within geometric groups, and moving the GT (poses, contacts) with it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spaformer.geometry.rotation import random_quaternions
from spaformer.scoring import matching as matching_mod
from spaformer.scoring.matching import (
    apply_matching,
    check_matching,
    group_cost_matrices,
    match_within_groups,
    multi_member_groups,
    point_subset,
    remap_contacts,
)
from spaformer.scoring.metrics import part_chamfer

POINT = np.zeros((1, 3), dtype=np.float32)


def _row_of_parts(hm, xs, geo, shape_id="row"):
    """Single-point parts at (x, 0, 0), GT identity rotations."""
    return hm.shape([POINT] * len(xs), [hm.pose((x, 0, 0)) for x in xs], geo_ids=geo, shape_id=shape_id)


def test_swap_within_group_and_identity_elsewhere(hm):
    s = hm.bench()
    b = hm.batch_of(s)
    assert match_within_groups(hm.swapped_legs(s), b).tolist() == [0, 2, 1]
    assert match_within_groups(b.poses, b).tolist() == [0, 1, 2]


def test_group_zero_is_matched(hm):
    s = hm.bench(legs_first=True)  # legs are group 0
    assert match_within_groups(hm.swapped_legs(s), hm.batch_of(s)).tolist() == [1, 0, 2]


def test_three_member_cycle_and_several_shapes(hm):
    # Shape 1: a singleton then a group of three at x = 1, 2, 3, predicted cyclically shifted.
    # Shape 2: a pair predicted swapped. Matching must undo both and never cross shapes.
    s1 = _row_of_parts(hm, [0, 1, 2, 3], [0, 1, 1, 1], "s1")
    s2 = _row_of_parts(hm, [10, 11], [0, 0], "s2")
    b = hm.batch_of(s1, s2)
    pred = hm.poses_tensor([hm.pose((x, 0, 0)) for x in [0, 2, 3, 1, 11, 10]])
    perm = match_within_groups(pred, b, num_points=None)
    assert perm.tolist() == [0, 2, 3, 1, 5, 4]
    check_matching(perm, b)
    assert torch.equal(apply_matching(b, perm).poses, pred)


def test_cost_matrices_come_from_one_batched_chamfer_call(hm, monkeypatch):
    calls = []
    real = matching_mod.rigid_copy_chamfer

    def counting(points, pose_x, pose_y, cloud=None, workers=1, trees=None):
        calls.append(pose_x.shape[0])
        return real(points, pose_x, pose_y, cloud, workers, trees)

    monkeypatch.setattr(matching_mod, "rigid_copy_chamfer", counting)
    s1 = _row_of_parts(hm, [0, 1, 2, 3], [0, 1, 1, 1], "s1")
    s2 = _row_of_parts(hm, [10, 11, 12, 13], [0, 0, 1, 1], "s2")
    b = hm.batch_of(s1, s2)
    match_within_groups(b.poses, b)
    assert calls == [3 * 3 + 2 * 2 + 2 * 2]  # every pair of every group, in one call


def test_cost_matrix_entries_are_part_chamfers(hm):
    s = hm.bench()
    b = hm.batch_of(s)
    pred = hm.swapped_legs(s)
    layout = multi_member_groups(b)
    assert layout.members.tolist() == [1, 2] and layout.offsets.tolist() == [0, 2]
    cost = group_cost_matrices(pred, b, layout, None, 0).reshape(2, 2)
    # C[i, j] is slot i's part chamfer if it plays slot j: zero on the swap, the leg offset else.
    want = torch.stack([part_chamfer(pred[[i, i]], b.poses[[1, 2]], b.points[[i, i]]) for i in (1, 2)])
    assert torch.allclose(cost, want, atol=1e-7)
    assert cost[0, 1] == 0 and cost[1, 0] == 0 and cost[0, 0] > 0.3


def test_point_subset_is_fixed_by_the_seed():
    a, b, c = point_subset(1000, 100, 0), point_subset(1000, 100, 0), point_subset(1000, 100, 1)
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert len(a) == 100 and len(torch.unique(a)) == 100 and bool((a[1:] > a[:-1]).all())
    assert point_subset(50, 100, 0) is None and point_subset(50, None, 0) is None
    with pytest.raises(ValueError, match="num_points"):
        point_subset(50, 0, 0)


def test_contacts_follow_the_matched_slots(hm):
    s = hm.bench()
    b = hm.batch_of(s, hm.bench(shape_id="b2"))
    perm = torch.tensor([0, 2, 1, 3, 4, 5])
    rows = remap_contacts(b, perm)
    # Shape 1's rows (seat, leg1), (leg1, seat), (seat, leg2), (leg2, seat): GT leg1 is now played
    # by slot 2 and leg2 by slot 1; the stored points stay with the GT part they belong to.
    assert rows[:4, :2].tolist() == [[0, 2], [2, 0], [0, 1], [1, 0]]
    assert torch.equal(rows[:, 2:], b.contacts[:, 2:])
    assert torch.equal(rows[4:], b.contacts[4:])
    moved = apply_matching(b, perm)
    assert torch.equal(moved.poses, b.poses[perm]) and torch.equal(moved.points, b.points)


def test_check_matching_rejects_bad_permutations(hm):
    b = hm.batch_of(hm.bench(), hm.bench(shape_id="b2"))
    with pytest.raises(ValueError, match="another shape"):
        check_matching(torch.tensor([3, 1, 2, 0, 4, 5]), b)
    with pytest.raises(ValueError, match="not a permutation"):
        check_matching(torch.tensor([0, 0, 2, 3, 4, 5]), b)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        check_matching(torch.arange(5), b)
    with pytest.raises(ValueError, match=r"\(6, 7\)"):
        match_within_groups(torch.zeros(6, 4), b)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), sizes=st.lists(st.integers(1, 4), min_size=1, max_size=4))
def test_matching_is_an_optimal_permutation_within_groups(hm, seed, sizes):
    rng = np.random.default_rng(seed)
    geo = np.repeat(np.arange(len(sizes)), sizes)
    p = len(geo)
    pts = rng.uniform(-0.5, 0.5, (8, 3)).astype(np.float32)  # every part has the same shape
    gen = torch.Generator().manual_seed(seed)
    gt = torch.cat([torch.rand(p, 3, generator=gen), random_quaternions(p, gen)], 1)
    s = hm.shape([pts] * p, gt.tolist(), geo_ids=rng.permutation(geo).tolist())
    b = hm.batch_of(s)
    pred = torch.cat([torch.rand(p, 3, generator=gen), random_quaternions(p, gen)], 1)
    perm = match_within_groups(pred, b, num_points=None)
    check_matching(perm, b)
    assert torch.equal(b.geo_ids[perm], b.geo_ids)
    assert torch.equal(perm, match_within_groups(pred, b, num_points=None))  # deterministic
    matched = part_chamfer(pred, b.poses[perm], b.points).sum()
    identity = part_chamfer(pred, b.poses, b.points).sum()
    assert matched <= identity + 1e-6
