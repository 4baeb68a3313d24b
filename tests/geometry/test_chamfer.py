"""Exact chamfer distance: hand-derived values, the dense reference, gradients, the GPU path on CPU."""

from __future__ import annotations

import itertools

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import spaformer.geometry.chamfer as chamfer_mod
from spaformer.geometry.chamfer import (
    _nn_blocked,
    _nn_kdtree,
    _segment_ids,
    chamfer_batched,
    chamfer_dense,
    chamfer_distance,
    chamfer_packed,
    nearest_neighbors,
)

SETTINGS = settings(max_examples=40, deadline=None)
CUBE = torch.tensor(list(itertools.product((0.0, 1.0), repeat=3)), dtype=torch.float64)  # (8, 3) corners


def t(*rows) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float64)


def offsets(*counts: int) -> torch.Tensor:
    return torch.tensor([0, *itertools.accumulate(counts)])


def random_cloud(n: int, seed: int, scale=1.0, shift=0.0, dtype=torch.float64) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    unit = torch.rand(n, 3, generator=g, dtype=torch.float64)
    scale, shift = torch.as_tensor(scale, dtype=torch.float64), torch.as_tensor(shift, dtype=torch.float64)
    return (unit * scale + shift).to(dtype)


# ---------------------------------------------------------------- hand-derived values


def test_two_single_points():
    # |(1, 2, 2)|^2 = 9 in each direction.
    assert chamfer_distance(t([0, 0, 0]), t([1, 2, 2])).item() == pytest.approx(18.0)


def test_two_points_against_one():
    # x -> y: mean(0, 1) = 0.5; y -> x: 0.
    assert chamfer_distance(t([0, 0, 0], [1, 0, 0]), t([0, 0, 0])).item() == pytest.approx(0.5)


def test_cube_corners_against_the_centre():
    # Every corner is 3 * 0.5^2 = 0.75 from the centre: 0.75 + 0.75.
    assert chamfer_distance(CUBE, t([0.5, 0.5, 0.5])).item() == pytest.approx(1.5)


def test_cube_corners_against_shifted_corners():
    # Each corner's nearest is its own copy at 0.1^2 (the next is >= 0.9^2): 0.01 + 0.01.
    assert chamfer_distance(CUBE, CUBE + t([0.1, 0, 0])).item() == pytest.approx(0.02)


def test_unit_cube_against_doubled_cube():
    # {0,1}^3 vs {0,2}^3: per coordinate, 0 -> 0 costs 0 and 1 <-> {0, 2} (or 2 -> 1) costs 1, so each
    # corner costs its number of non-zero coordinates: mean 1.5 in each direction.
    assert chamfer_distance(CUBE, 2 * CUBE).item() == pytest.approx(3.0)


def test_batched_and_packed_agree_with_single_pairs():
    x = torch.stack([CUBE, CUBE + t([0.1, 0, 0])])
    y = torch.stack([t(*[[0.5, 0.5, 0.5]] * 8), CUBE])
    assert torch.allclose(chamfer_batched(x, y), t(1.5, 0.02))
    packed = chamfer_packed(torch.cat([CUBE, t([0, 0, 0], [1, 0, 0])]), offsets(8, 2),
                            torch.cat([t([0.5, 0.5, 0.5]), t([0, 0, 0])]), offsets(1, 1))
    assert torch.allclose(packed, t(1.5, 0.5))


def test_neighbours_never_come_from_another_pair():
    # Cloud 1 of src sits on cloud 0 of ref but must be matched to cloud 1 of ref, 100 away.
    src = t([0, 0, 0], [0, 0, 0])
    ref = t([0, 0, 0], [100, 0, 0], [101, 0, 0])
    nn = nearest_neighbors(src, offsets(1, 1), ref, offsets(1, 2))
    assert nn.tolist() == [0, 1]
    assert torch.allclose(chamfer_packed(src, offsets(1, 1), ref, offsets(1, 2)), t(0.0, 10000.0 + 10100.5))


def test_nearest_neighbors_within_a_maximum_distance():
    # Distances to the nearest ref point: 0.1, 0.5, 2.0 (pair 0) and 0.3 (pair 1).
    src = t([0.1, 0, 0], [0.5, 0, 0], [2, 0, 0], [10.3, 0, 0])
    ref = t([0, 0, 0], [-1, 0, 0], [10, 0, 0])
    nn = nearest_neighbors(src, offsets(3, 1), ref, offsets(2, 1), max_distance=0.4)
    assert nn.tolist() == [0, -1, -1, 2]
    assert nearest_neighbors(src, offsets(3, 1), ref, offsets(2, 1)).tolist() == [0, 0, 0, 2]


def test_nearest_neighbors_rejects_mismatched_clouds():
    with pytest.raises(ValueError, match="src has 2 clouds but ref has 1"):
        nearest_neighbors(torch.zeros(2, 3), offsets(1, 1), torch.zeros(2, 3), offsets(2))
    with pytest.raises(ValueError, match="a cloud of src has an empty reference cloud"):
        nearest_neighbors(torch.zeros(2, 3), offsets(1, 1), torch.zeros(2, 3), offsets(2, 0))


# ---------------------------------------------------------------- against the dense reference


@pytest.mark.parametrize(
    ("n", "m", "x_shift", "y_shift", "scale"),
    [(200, 200, 0.0, 0.0, 1.0), (300, 17, 0.0, 0.0, (3.0, 1.0, 0.2)), (1, 50, 0.0, 0.0, 1.0),
     (150, 120, 0.0, (100.0, 0.0, 0.0), 1.0),  # clouds far apart from each other
     (150, 120, 1e4, 1e4, 1.0)],  # both far from the origin
)
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_equals_dense_reference(n, m, x_shift, y_shift, scale, dtype):
    x = random_cloud(n, 1, scale, x_shift, dtype)
    y = random_cloud(m, 2, scale, y_shift, dtype)
    ref = chamfer_dense(x.double(), y.double())
    assert chamfer_distance(x, y).item() == pytest.approx(ref.item(), rel=1e-5)
    assert chamfer_dense(x, y).item() == pytest.approx(ref.item(), rel=1e-5)


def test_dense_reference_is_exact_far_from_the_origin():
    # torch.cdist alone computes |x|^2 + |y|^2 - 2 x.y, which gives 0 for this float32 pair.
    x = random_cloud(300, 3, 0.01, 1000.0, torch.float32)
    y = random_cloud(300, 4, 0.01, 1000.0, torch.float32)
    exact = chamfer_distance(x.double(), y.double()).item()
    assert exact > 1e-6
    assert chamfer_dense(x, y).item() == pytest.approx(exact, rel=1e-3)


def test_packed_variable_sizes_equal_dense_per_pair():
    xs = [random_cloud(n, 10 + i, scale=(1 + i, 1.0, 0.5)) for i, n in enumerate((5, 60, 17, 1))]
    ys = [random_cloud(m, 20 + i, shift=0.3 * i) for i, m in enumerate((30, 2, 45, 9))]
    out = chamfer_packed(torch.cat(xs), offsets(*map(len, xs)), torch.cat(ys), offsets(*map(len, ys)))
    expected = torch.stack([chamfer_dense(x, y) for x, y in zip(xs, ys, strict=True)])
    assert torch.allclose(out, expected, rtol=1e-10)


@pytest.mark.parametrize("tree_points", [1 << 30, 60, 7])
def test_kdtree_grouping_does_not_change_values(monkeypatch, tree_points):
    # 60 points: several clouds per tree and some clouds alone; 7: every cloud alone, most too big.
    monkeypatch.setattr(chamfer_mod, "_TREE_POINTS", tree_points)
    xs = [random_cloud(n, 70 + i, shift=(3.0 * i, 0.0, 0.0)) for i, n in enumerate((5, 40, 17, 1, 30, 8))]
    ys = [random_cloud(m, 80 + i, shift=(3.0 * i, 0.1, 0.0)) for i, m in enumerate((30, 2, 45, 9, 12, 70))]
    out = chamfer_packed(torch.cat(xs), offsets(*map(len, xs)), torch.cat(ys), offsets(*map(len, ys)))
    expected = torch.stack([chamfer_dense(x, y) for x, y in zip(xs, ys, strict=True)])
    assert torch.allclose(out, expected, rtol=1e-10)


@pytest.mark.parametrize("workers", [2, 3, -1])
def test_searches_on_several_threads_give_the_same_neighbours(monkeypatch, workers):
    # 60 points per tree: the six pairs make several trees, split among the threads.
    monkeypatch.setattr(chamfer_mod, "_TREE_POINTS", 60)
    xs = [random_cloud(n, 90 + i, shift=(3.0 * i, 0.0, 0.0)) for i, n in enumerate((5, 40, 17, 1, 30, 8))]
    ys = [random_cloud(m, 95 + i, shift=(3.0 * i, 0.1, 0.0)) for i, m in enumerate((30, 2, 45, 9, 12, 70))]
    x, y = torch.cat(xs), torch.cat(ys)
    xo, yo = offsets(*map(len, xs)), offsets(*map(len, ys))
    serial = nearest_neighbors(x, xo, y, yo, workers=1)
    assert torch.equal(nearest_neighbors(x, xo, y, yo, workers=workers), serial)
    assert torch.equal(chamfer_packed(x, xo, y, yo, workers=workers), chamfer_packed(x, xo, y, yo))


def test_batched_equals_dense_batched():
    x = torch.stack([random_cloud(100, s) for s in range(6)])
    y = torch.stack([random_cloud(80, 100 + s, shift=0.2 * s) for s in range(6)])
    assert torch.allclose(chamfer_batched(x, y), chamfer_dense(x, y), rtol=1e-10)
    assert chamfer_batched(x[:0], y[:0]).shape == (0,)


@pytest.mark.parametrize(("n", "m"), [(64, 64), (90, 31)])
def test_gradient_equals_dense_gradient(n, m):
    x = random_cloud(n, 5, (2.0, 1.0, 0.5)).requires_grad_(True)
    y = random_cloud(m, 6, (1.0, 1.5, 0.5), 0.2).requires_grad_(True)
    gx, gy = torch.autograd.grad(chamfer_distance(x, y), (x, y))
    rx, ry = torch.autograd.grad(chamfer_dense(x, y), (x, y))
    assert torch.allclose(gx, rx, atol=1e-12) and torch.allclose(gy, ry, atol=1e-12)


def test_packed_gradient_equals_dense_gradient():
    xs = [random_cloud(n, 30 + n) for n in (10, 25)]
    ys = [random_cloud(m, 40 + m, shift=0.1) for m in (7, 33)]
    x, y = torch.cat(xs).requires_grad_(True), torch.cat(ys).requires_grad_(True)
    w = t(1.0, -2.0)  # a weighted sum tells the pairs apart
    gx, gy = torch.autograd.grad((chamfer_packed(x, offsets(10, 25), y, offsets(7, 33)) * w).sum(), (x, y))
    xd, yd = [c.clone().requires_grad_(True) for c in xs], [c.clone().requires_grad_(True) for c in ys]
    loss = sum(wi * chamfer_dense(a, b) for wi, a, b in zip(w, xd, yd, strict=True))
    loss.backward()
    assert torch.allclose(gx, torch.cat([a.grad for a in xd]), atol=1e-12)
    assert torch.allclose(gy, torch.cat([b.grad for b in yd]), atol=1e-12)


# ---------------------------------------------------------------- the GPU path, run on CPU tensors


def _nn_sq_dist(src, ref, nn):
    return (src - ref[nn]).square().sum(-1)


@pytest.mark.parametrize("block", [1 << 26, 2000, 400])
def test_blocked_path_equals_kdtree_path(monkeypatch, block):
    # 1 << 26 elements: one padded block for all pairs; 2000: pairs 0-2 share a padded block and pair 3
    # (300 x 10 points) is split into blocks; 400: pair 0 alone, pairs 1-2 together, pair 3 split.
    monkeypatch.setattr(chamfer_mod, "_BLOCK_ELEMENTS", block)
    src_counts, ref_counts = (5, 8, 1, 300), (50, 3, 20, 10)
    src = torch.cat([random_cloud(n, 50 + i, (1.0, 2.0, 3.0), 1e3 * i) for i, n in enumerate(src_counts)])
    ref = torch.cat([random_cloud(m, 60 + i, 1.0, 1e3 * i) for i, m in enumerate(ref_counts)])
    s_ids, r_ids = _segment_ids(offsets(*src_counts)), _segment_ids(offsets(*ref_counts))
    kd = _nn_kdtree(src, s_ids, ref, r_ids, 1)
    blocked = _nn_blocked(src, s_ids, ref, r_ids)
    assert torch.equal(r_ids[blocked], s_ids)  # never a neighbour from another pair
    assert torch.allclose(_nn_sq_dist(src, ref, blocked), _nn_sq_dist(src, ref, kd), rtol=1e-12, atol=0)
    # src may come in any order.
    perm = torch.randperm(len(src), generator=torch.Generator().manual_seed(0))
    assert torch.equal(_nn_blocked(src[perm], s_ids[perm], ref, r_ids), blocked[perm])


def test_blocked_path_is_exact_for_float32_clouds_far_from_the_origin():
    # The mm form of cdist picks wrong neighbours here (|x|^2 ~ 1e6 swamps d^2 ~ 1e-5).
    x = random_cloud(500, 7, 0.01, 1000.0, torch.float32)
    y = random_cloud(400, 8, 0.01, 1000.0, torch.float32)
    ids_x, ids_y = torch.zeros(500, dtype=torch.long), torch.zeros(400, dtype=torch.long)
    nn = _nn_blocked(x, ids_x, y, ids_y)
    d = _nn_sq_dist(x.double(), y.double(), nn)
    d_exact = _nn_sq_dist(x.double(), y.double(), _nn_kdtree(x, ids_x, y, ids_y, 1))
    assert d.sum().item() == pytest.approx(d_exact.sum().item(), rel=1e-4)


def test_blocked_path_rejects_an_empty_reference_cloud():
    with pytest.raises(ValueError, match="empty reference cloud"):
        _nn_blocked(t([0, 0, 0], [1, 1, 1]), torch.tensor([0, 1]), t([0, 0, 0]), torch.tensor([0]))


# ---------------------------------------------------------------- properties


@st.composite
def cloud_pair(draw):
    n, m = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    seed = draw(st.integers(0, 10**6))
    spread = draw(st.floats(1e-3, 1e3))
    shift = draw(st.floats(-1e3, 1e3))
    return random_cloud(n, seed, spread), random_cloud(m, seed + 1, spread, shift)


@SETTINGS
@given(cloud_pair())
def test_symmetric_nonnegative_and_equal_to_dense(pair):
    x, y = pair
    xy, yx = chamfer_distance(x, y), chamfer_distance(y, x)
    assert xy.item() == pytest.approx(yx.item(), rel=1e-12)
    assert xy.item() >= 0
    assert xy.item() == pytest.approx(chamfer_dense(x, y).item(), rel=1e-5, abs=1e-12)


@SETTINGS
@given(cloud_pair())
def test_zero_on_identical_clouds(pair):
    x, _ = pair
    assert chamfer_distance(x, x).item() == 0.0
    assert chamfer_distance(x, x[torch.randperm(len(x))]).item() == 0.0


# ---------------------------------------------------------------- malformed input


@pytest.mark.parametrize(
    ("x", "x_off", "match"),
    [
        (torch.zeros(4, 2), offsets(4), r"x: expected packed points of shape \(n, 3\)"),
        (torch.zeros(4, 3, dtype=torch.long), offsets(4), "x: expected floating-point"),
        (torch.zeros(4, 3), torch.tensor([1, 4]), "x: offsets must start at 0 and end at 4"),
        (torch.zeros(4, 3), torch.tensor([0, 3]), "x: offsets must start at 0 and end at 4"),
        (torch.zeros(4, 3), torch.tensor([0.0, 4.0]), "x: offsets must be a 1-D integer tensor"),
        (torch.zeros(4, 3), torch.tensor([0, 0, 4]), "x: every cloud needs at least one point"),
        (torch.tensor([[0.0, float("nan"), 0.0]] * 4), offsets(4), "x: contains NaN or infinite"),
        (torch.tensor([[0.0, float("inf"), 0.0]] * 4), offsets(4), "x: contains NaN or infinite"),
    ],
)
def test_packed_rejects_malformed_x(x, x_off, match):
    with pytest.raises(ValueError, match=match):
        chamfer_packed(x, x_off, torch.zeros(2, 3), offsets(2))


def test_packed_rejects_different_cloud_counts():
    with pytest.raises(ValueError, match="x has 2 clouds but y has 1"):
        chamfer_packed(torch.zeros(4, 3), offsets(2, 2), torch.zeros(2, 3), offsets(2))


def test_packed_with_no_clouds_is_empty():
    assert chamfer_packed(torch.zeros(0, 3), offsets(), torch.zeros(0, 3), offsets()).shape == (0,)


def test_batched_and_single_reject_wrong_shapes():
    with pytest.raises(ValueError, match=r"expected \(K, N, 3\) and \(K, M, 3\)"):
        chamfer_batched(torch.zeros(2, 5, 3), torch.zeros(3, 5, 3))
    with pytest.raises(ValueError, match=r"expected clouds \(N, 3\) and \(M, 3\), got \(2, 5, 3\)"):
        chamfer_distance(torch.zeros(2, 5, 3), torch.zeros(5, 3))
    with pytest.raises(ValueError, match="every cloud needs at least one point"):
        chamfer_distance(torch.zeros(0, 3), torch.zeros(5, 3))
