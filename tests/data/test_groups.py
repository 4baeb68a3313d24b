"""Geometric groups, reflection flags and contacts, on hand-made shapes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spaformer.data.groups import find_contacts, geometric_groups, reflection_flags, sampling_floor
from spaformer.data.record import BuildConfig
from spaformer.geometry.chamfer import chamfer_dense
from spaformer.geometry.frames import canonical_frame
from spaformer.geometry.rotation import apply_pose


def posed_contact_points(a) -> np.ndarray:
    """The contact points of ``a``, each mapped from its part's canonical frame to the shape: (K, 3)."""
    parts = a.contacts[:, 0].astype(int)
    pts = torch.from_numpy(a.contacts[:, None, 2:].copy())
    return apply_pose(torch.from_numpy(a.poses[parts]), pts)[:, 0].numpy()


# ---------------------------------------------------------------- groups


def test_table_legs_form_one_group_and_the_top_another(table):
    assert table.geo_ids.tolist() == [0, 1, 1, 1, 1]
    assert table.geo_ids.dtype == np.int32


def test_labels_split_groups(hand):
    a = hand.build(hand.table_parts(), "t", sem_labels=["top", "leg", "leg", "leg", "front_leg"])
    assert a.geo_ids.tolist() == [0, 1, 1, 1, 2]
    unlabelled = hand.build(hand.table_parts(), "t")
    assert unlabelled.geo_ids.tolist() == [0, 1, 1, 1, 1]


def test_groups_are_numbered_by_first_appearance():
    a, b, c = [1.0, 0.5, 0.2], [0.3, 0.2, 0.1], [2.0, 1.0, 1.0]
    assert geometric_groups(np.array([a, b, a, c, b])).tolist() == [0, 1, 0, 2, 1]
    assert geometric_groups(np.array([a])).tolist() == [0]


def test_group_tolerance_is_ten_percent_of_the_mean_norm():
    e = np.array([1.0, 0.5, 0.2])
    # |e - 1.09 e| = 0.09 |e| < 0.1 * (|e| + 1.09 |e|) / 2 = 0.1045 |e|: same group.
    assert geometric_groups(np.array([e, 1.09 * e])).tolist() == [0, 0]
    # |e - 1.12 e| = 0.12 |e| > 0.106 |e|: different groups.
    assert geometric_groups(np.array([e, 1.12 * e])).tolist() == [0, 1]
    assert geometric_groups(np.array([e, 1.12 * e]), tolerance=0.2).tolist() == [0, 0]


def test_groups_with_labels_need_equal_labels():
    e = np.array([[1.0, 0.5, 0.2]] * 3)
    assert geometric_groups(e, ["a", "b", "a"]).tolist() == [0, 1, 0]


# ---------------------------------------------------------------- reflection flags


def test_boxes_are_mirror_symmetric_along_all_three_axes(table):
    assert table.sym.dtype == np.bool_ and table.sym.shape == (5, 3)
    assert table.sym.all()


def test_an_l_shape_is_symmetric_only_across_its_thickness(hand):
    a = hand.build([hand.l_shape()], "L", "X", config=BuildConfig(n_points=432))
    assert a.sym.tolist() == [[False, False, True]]
    box = hand.build([hand.grid_box((0, 0, 0), (2.0, 1.0, 0.3), 6)], "box", "X", config=BuildConfig(n_points=216))
    assert box.sym.tolist() == [[True, True, True]]


def test_sampling_floor_of_a_regular_grid_is_its_spacing_squared(hand):
    # A 6 x 6 x 6 grid of side 1 has spacing 0.2: every point's nearest other point is 0.2 away.
    grid = hand.grid_box((0, 0, 0), (1.0, 1.0, 1.0), 6)
    np.testing.assert_allclose(sampling_floor(grid[None]), [0.04], rtol=1e-9)


@pytest.mark.parametrize("tolerance", [1.0, 8.0, 100.0])
def test_reflection_flags_compare_the_mirror_chamfer_with_the_sampling_floor(hand, tolerance):
    pts = hand.l_shape()
    canon = canonical_frame(pts).to_canonical(pts)
    floor = sampling_floor(canon[None])[0]
    ratios = []
    for axis in range(3):
        mirrored = canon.copy()
        mirrored[:, axis] *= -1
        cd = chamfer_dense(torch.from_numpy(canon), torch.from_numpy(mirrored)).item()
        ratios.append(cd / floor)
    assert ratios[2] < 1e-9 and min(ratios[:2]) > 1.0  # only the thickness is a mirror plane
    flags = reflection_flags(canon[None], tolerance)
    assert flags.tolist() == [[r < tolerance for r in ratios]]


# ---------------------------------------------------------------- contacts


def test_table_contacts_are_the_top_corners(table):
    pairs = table.contacts[:, :2].astype(int).tolist()
    assert pairs == [[0, 1], [0, 2], [0, 3], [0, 4], [1, 0], [2, 0], [3, 0], [4, 0]]
    # Each leg shares one top corner (+-0.5, 0.7, +-0.3) with the top; in the normalised shape
    # (centre (0, 0.375, 0), scale 1) that is (+-0.5, 0.325, +-0.3), the same for (0, j) and (j, 0).
    corners = [(sx * 0.5, 0.325, sz * 0.3) for sx in (1, -1) for sz in (1, -1)]
    np.testing.assert_allclose(posed_contact_points(table), corners + corners, atol=1e-6)


def test_touching_boxes_have_one_contact_each_way(hand):
    a = hand.build(hand.touching_boxes(), "pair")
    assert a.contacts.shape == (2, 5) and a.contacts.dtype == np.float32
    assert a.contacts[:, :2].tolist() == [[0, 1], [1, 0]]
    # The shared point (0.5, 0.2, 0.25), with the shape's centre (0, 0.3, 0) and scale 1.
    np.testing.assert_allclose(posed_contact_points(a), [[0.5, -0.1, 0.25]] * 2, atol=1e-6)


def test_far_apart_boxes_have_no_contacts(hand):
    parts = [hand.grid_box((0, 0, 0), (1.0, 0.2, 0.5)), hand.grid_box((3, 0, 0), (0.2, 0.4, 0.3))]
    a = hand.build(parts, "far")
    assert a.contacts.shape == (0, 5) and a.contacts.dtype == np.float32


def test_contact_threshold_is_a_strict_squared_distance():
    # Closest points at squared distance 0.03^2 = 0.0009 < 1e-3: in contact; 0.04^2 = 0.0016: not.
    near = np.array([[[0, 0, 0], [1, 0, 0]], [[1.03, 0, 0], [5, 0, 0]]], dtype=float)
    pairs, idx = find_contacts(near)
    assert pairs.tolist() == [[0, 1], [1, 0]] and idx.tolist() == [1, 0]
    far = near.copy()
    far[1, 0, 0] = 1.04
    pairs, idx = find_contacts(far)
    assert pairs.shape == (0, 2) and idx.shape == (0,)
    assert find_contacts(far, threshold=0.002)[0].tolist() == [[0, 1], [1, 0]]


def test_contacts_between_overlapping_and_diagonal_parts():
    # Part 1 lies inside part 0's box but its points are >= 0.5 from part 0's; part 2 is diagonal to
    # part 0 (squared distance 0.02^2 + 0.02^2 = 0.0008); part 3 is near part 2 only (0.0004).
    p0 = np.array([[0, 0, 0], [1, 1, 0]], dtype=float)
    p1 = np.array([[0.5, 0.5, 0], [0.6, 0.4, 0]], dtype=float)
    p2 = np.array([[1.02, 1.02, 0], [1.5, 1.5, 0]], dtype=float)
    p3 = np.array([[1.5, 1.52, 0], [3.0, 3.0, 0]], dtype=float)
    pairs, idx = find_contacts(np.stack([p0, p1, p2, p3]))
    assert pairs.tolist() == [[0, 2], [2, 0], [2, 3], [3, 2]]
    assert idx.tolist() == [1, 0, 1, 0]


def test_single_part_has_no_contacts():
    pairs, idx = find_contacts(np.zeros((1, 4, 3)))
    assert pairs.shape == (0, 2) and idx.shape == (0,)


def test_reflection_flags_agree_within_a_group_by_majority():
    from spaformer.data.groups import group_consensus_flags

    flags = np.array([[1, 0, 1], [1, 1, 0], [0, 1, 0], [1, 0, 0], [0, 1, 1], [1, 0, 1]], dtype=bool)
    # Group 0 = parts 0-2: axis 0 set in 2 of 3 (set), axis 1 in 2 of 3 (set), axis 2 in 1 of 3 (clear).
    # Group 1 = parts 3-4: every axis is a 1-1 tie (cleared). Part 5 is alone and keeps its flags.
    got = group_consensus_flags(flags, np.array([0, 0, 0, 1, 1, 2]))
    assert got.astype(int).tolist() == [[1, 1, 0]] * 3 + [[0, 0, 0]] * 2 + [[1, 0, 1]]


def test_built_records_have_one_set_of_flags_per_group(table):
    for gid in np.unique(table.geo_ids):
        members = table.sym[table.geo_ids == gid]
        assert (members == members[0]).all()
