"""The rigid-copy chamfers equal the general chamfer on the posed clouds, and prune exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spaformer.geometry.chamfer import chamfer_batched, chamfer_packed
from spaformer.geometry.kdtree import (
    build_tree,
    kdtree_threads,
    nearest_sq_distances,
    query_tree,
    search_in_threads,
    thread_count,
)
from spaformer.geometry.rigid_chamfer import assembled_chamfer, canonical_trees, rigid_copy_chamfer
from spaformer.geometry.rotation import apply_pose, random_quaternions

IDENTITY_Q = [1.0, 0.0, 0.0, 0.0]


def _pose(t, q=IDENTITY_Q) -> list[float]:
    return [*t, *q]


def test_two_point_cloud_by_hand():
    # p = {0, 1} on x; X = p, Y = p + 0.5: every nearest distance is 0.5, so each direction's mean
    # of squared distances is 0.25 and CD = 0.5.
    p = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0]]], dtype=torch.float64)
    r = rigid_copy_chamfer(p, torch.tensor([_pose([0, 0, 0])]), torch.tensor([_pose([0.5, 0, 0])]))
    assert r.chamfer.tolist() == pytest.approx([0.5])
    assert r.x_to_y[0].tolist() == pytest.approx([0.25, 0.25])
    assert r.y_to_x[0].tolist() == pytest.approx([0.25, 0.25])


def _noisy(poses: torch.Tensor, sigma: float, gen: torch.Generator) -> torch.Tensor:
    out = poses.clone()
    out[:, :3] += sigma * torch.randn(len(poses), 3, generator=gen)
    q = out[:, 3:] + sigma * torch.randn(len(poses), 4, generator=gen)
    out[:, 3:] = q / q.norm(dim=1, keepdim=True)
    return out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), sigma=st.sampled_from([0.0, 0.003, 0.05, 0.5, 2.0]),
       n=st.integers(1, 60))
def test_equals_the_general_chamfer_on_posed_clouds(seed, sigma, n):
    gen = torch.Generator().manual_seed(seed)
    k = 5
    pts = torch.rand(k, n, 3, generator=gen, dtype=torch.float64) * torch.rand(k, 1, 3, generator=gen) - 0.3
    gt = torch.cat([torch.randn(k, 3, generator=gen), random_quaternions(k, gen)], 1).double()
    pred = _noisy(gt, sigma, gen)
    r = rigid_copy_chamfer(pts, pred, gt)
    ref = chamfer_batched(apply_pose(pred, pts), apply_pose(gt, pts))
    torch.testing.assert_close(r.chamfer, ref, rtol=1e-9, atol=1e-12)
    # Shapes of 2 and 3 parts: the union chamfer equals the packed chamfer of the posed unions.
    offsets = torch.tensor([0, 2, 5])
    x = apply_pose(pred, pts).reshape(-1, 3)
    y = apply_pose(gt, pts).reshape(-1, 3)
    ref_scd = chamfer_packed(x, offsets * n, y, offsets * n)
    torch.testing.assert_close(assembled_chamfer(pts, pred, gt, offsets, r), ref_scd, rtol=1e-9, atol=1e-12)


def test_pairs_may_share_a_canonical_cloud():
    gen = torch.Generator().manual_seed(3)
    pts = torch.rand(2, 30, 3, generator=gen, dtype=torch.float64)
    cloud = torch.tensor([0, 0, 1, 0])
    px = torch.cat([torch.randn(4, 3, generator=gen), random_quaternions(4, gen)], 1).double()
    py = _noisy(px, 0.1, gen)
    r = rigid_copy_chamfer(pts, px, py, cloud, trees=canonical_trees(pts, [0, 1]))
    ref = chamfer_batched(apply_pose(px, pts[cloud]), apply_pose(py, pts[cloud]))
    torch.testing.assert_close(r.chamfer, ref, rtol=1e-9, atol=1e-12)


def test_shape_chamfer_searches_the_other_parts():
    # Two unit-spaced parts swapped by the prediction: each predicted part lies exactly on the other
    # GT part, so the shape chamfer is 0 although each part's own distance is 1 (only the search of
    # the other part finds that).
    p = torch.tensor([[[0.0, 0, 0], [0.0, 1, 0]], [[0.0, 0, 0], [0.0, 1, 0]]], dtype=torch.float64)
    gt = torch.tensor([_pose([0, 0, 0]), _pose([1, 0, 0])], dtype=torch.float64)
    pred = gt.flip(0)
    r = rigid_copy_chamfer(p, pred, gt)
    assert r.chamfer.tolist() == pytest.approx([2.0, 2.0])
    assert assembled_chamfer(p, pred, gt, torch.tensor([0, 2]), r).tolist() == pytest.approx([0.0])
    # As two shapes of one part each, nothing else can be searched: the part chamfers are the SCD.
    assert assembled_chamfer(p, pred, gt, torch.tensor([0, 1, 2]), r).tolist() == pytest.approx([2.0, 2.0])


def test_no_pairs_gives_empty_results():
    r = rigid_copy_chamfer(torch.zeros(0, 4, 3), torch.zeros(0, 7), torch.zeros(0, 7))
    assert r.chamfer.shape == (0,) and r.x_to_y.shape == (0, 4)


def test_mismatched_pairs_and_clouds_is_an_error():
    with pytest.raises(ValueError, match="give cloud="):
        rigid_copy_chamfer(torch.zeros(3, 4, 3), torch.zeros(2, 7), torch.zeros(2, 7))


def test_copies_on_several_threads_equal_one_thread():
    gen = torch.Generator().manual_seed(3)
    pts = torch.rand(6, 40, 3, generator=gen, dtype=torch.float64)
    gt = torch.cat([torch.randn(9, 3, generator=gen), random_quaternions(9, gen)], 1).double()
    pred = _noisy(gt, 0.05, gen)
    cloud = torch.tensor([0, 1, 1, 2, 3, 3, 3, 4, 5])  # some clouds serve several pairs
    one = rigid_copy_chamfer(pts, pred, gt, cloud, workers=1)
    two = rigid_copy_chamfer(pts, pred, gt, cloud, workers=2)
    assert torch.equal(one.chamfer, two.chamfer) and torch.equal(one.x_to_y, two.x_to_y)


def test_search_in_threads_runs_every_search_once_and_raises_their_errors():
    done: list[int] = []
    search_in_threads([lambda i=i: done.append(i) for i in range(7)], workers=3)
    assert sorted(done) == list(range(7))
    search_in_threads([], workers=2)  # nothing to do is fine

    def fails() -> None:
        raise ValueError("a cloud of src has an empty reference cloud")

    with pytest.raises(ValueError, match="empty reference cloud"):
        search_in_threads([lambda: None, fails, lambda: None], workers=2)


def test_query_tree_marks_points_beyond_the_bound():
    tree = build_tree(np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    with kdtree_threads(1):
        d, idx = query_tree(tree, np.array([[0.9, 0, 0], [5.0, 0, 0]]), max_distance=0.5)
    assert idx.tolist() == [1, -1]
    assert d[0] == pytest.approx(0.01) and np.isinf(d[1])


def test_nearest_sq_distances_lists_the_k_nearest_nearest_first():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    tree = build_tree(pts)
    with kdtree_threads(1):
        d = nearest_sq_distances(tree, pts, k=2)
    # each point finds itself (0) and then its nearest other point: 1, 1 and 2 away
    np.testing.assert_array_equal(d, [[0.0, 1.0], [0.0, 1.0], [0.0, 4.0]])
    with pytest.raises(ValueError, match="k must be 1 to the tree's 3 points"):
        nearest_sq_distances(tree, pts, k=4)


def test_thread_count():
    assert thread_count(2) == 2
    assert thread_count(-1) >= 1
    with pytest.raises(ValueError, match="workers"):
        thread_count(0)
