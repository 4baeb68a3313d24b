"""Quaternions and rotation matrices: hand-derived values and hypothesis properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spaformer.geometry.rotation import (
    IDENTITY_POSE,
    apply_pose,
    axis_aligned_rotations,
    axis_angle_to_quat,
    geodesic_angle,
    matrix_to_quat,
    nearest_axis_aligned,
    quat_canonical,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    random_quaternions,
    turn_assembly,
)

SETTINGS = settings(max_examples=60, deadline=None)
S2 = math.sqrt(0.5)


def f64(*values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float64)


@st.composite
def quaternions(draw) -> torch.Tensor:
    """Non-degenerate (not necessarily unit, not canonical) quaternions, float64 (4,)."""
    q = draw(st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4))
    q = torch.tensor(q, dtype=torch.float64)
    if q.norm() < 1e-2:
        q = q + f64(1.0, 0.5, -0.25, 0.125)
    return q


@st.composite
def points(draw, n: int = 5) -> torch.Tensor:
    v = draw(st.lists(st.floats(-10, 10, allow_nan=False), min_size=3 * n, max_size=3 * n))
    return torch.tensor(v, dtype=torch.float64).reshape(n, 3)


def same_rotation(q1: torch.Tensor, q2: torch.Tensor, atol: float = 1e-9) -> bool:
    return bool(torch.allclose(q1, q2, atol=atol) or torch.allclose(q1, -q2, atol=atol))


# ---------------------------------------------------------------- hand-derived values


def test_quat_to_matrix_of_90_degrees_about_each_axis():
    # 90 deg about z maps x -> y and y -> -x: columns of R are the images of the basis vectors.
    rz = quat_to_matrix(f64(S2, 0, 0, S2))
    assert torch.allclose(rz, f64(0, -1, 0, 1, 0, 0, 0, 0, 1).reshape(3, 3), atol=1e-12)
    rx = quat_to_matrix(f64(S2, S2, 0, 0))  # y -> z, z -> -y
    assert torch.allclose(rx, f64(1, 0, 0, 0, 0, -1, 0, 1, 0).reshape(3, 3), atol=1e-12)
    ry = quat_to_matrix(f64(S2, 0, S2, 0))  # z -> x, x -> -z
    assert torch.allclose(ry, f64(0, 0, 1, 0, 1, 0, -1, 0, 0).reshape(3, 3), atol=1e-12)


def test_quat_to_matrix_normalises_its_input():
    assert torch.allclose(quat_to_matrix(f64(2, 0, 0, 2)), quat_to_matrix(f64(S2, 0, 0, S2)), atol=1e-12)


def test_matrix_to_quat_of_known_matrices_is_canonical():
    rz = f64(0, -1, 0, 1, 0, 0, 0, 0, 1).reshape(3, 3)
    assert torch.allclose(matrix_to_quat(rz), f64(S2, 0, 0, S2), atol=1e-12)
    assert torch.allclose(matrix_to_quat(torch.eye(3, dtype=torch.float64)), f64(1, 0, 0, 0))
    # 180 deg about x: diag(1, -1, -1); w = 0, and the sign is fixed so that x > 0.
    assert torch.allclose(matrix_to_quat(torch.diag(f64(1, -1, -1))), f64(0, 1, 0, 0), atol=1e-12)


def test_quat_multiply_composes_right_to_left():
    qz, qx = f64(S2, 0, 0, S2), f64(S2, S2, 0, 0)
    # (qz * qx) applies qx first: e_y -> e_z (x turn) -> e_z (z turn leaves z); e_x -> e_x -> e_y.
    r = quat_to_matrix(quat_multiply(qz, qx))
    assert torch.allclose(r @ f64(0, 1, 0), f64(0, 0, 1), atol=1e-12)
    assert torch.allclose(r @ f64(1, 0, 0), f64(0, 1, 0), atol=1e-12)
    # Known product: i * j = k.
    assert torch.allclose(quat_multiply(f64(0, 1, 0, 0), f64(0, 0, 1, 0)), f64(0, 0, 0, 1))


def test_quat_rotate_of_known_points():
    q = axis_angle_to_quat(f64(0, 0, 1), f64(math.pi / 2))
    out = quat_rotate(q, f64(1, 0, 0, 0, 2, 0, 1, 1, 5).reshape(3, 3))
    assert torch.allclose(out, f64(0, 1, 0, -2, 0, 0, -1, 1, 5).reshape(3, 3), atol=1e-12)


@pytest.mark.parametrize(
    ("axis", "angle"),
    [((0, 0, 1), math.pi / 2), ((1, 0, 0), math.pi / 3), ((1, 1, 1), 2.0), ((0, 1, 0), math.pi),
     ((0, 3, 4), 1e-3)],
)
def test_geodesic_angle_of_axis_angle_rotations(axis, angle):
    q = axis_angle_to_quat(torch.tensor(axis, dtype=torch.float64), f64(angle))
    identity = f64(1, 0, 0, 0)
    assert geodesic_angle(identity, q).item() == pytest.approx(angle, rel=1e-9)
    assert geodesic_angle(q, identity).item() == pytest.approx(angle, rel=1e-9)
    # q and -q are one rotation.
    assert geodesic_angle(identity, -q).item() == pytest.approx(angle, rel=1e-9)


def test_geodesic_angle_is_accurate_for_small_angles_in_float32():
    # 2 * acos(dot) gives 9.8e-4 here (the dot rounds to 1 - 6e-8 in float32); atan2 keeps 1e-3.
    q = axis_angle_to_quat(torch.tensor([0.0, 0.0, 1.0]), torch.tensor(1e-3))
    assert geodesic_angle(torch.tensor([1.0, 0, 0, 0]), q).item() == pytest.approx(1e-3, rel=1e-5)


def test_geodesic_angle_has_a_finite_gradient_at_zero():
    q = torch.tensor([1.0, 0.0, 0.0, 0.0], requires_grad=True)
    geodesic_angle(q, torch.tensor([1.0, 0.0, 0.0, 0.0])).backward()
    assert torch.isfinite(q.grad).all()


def test_matrix_to_quat_has_finite_gradients_at_identity_and_half_turns():
    for m in (torch.eye(3), torch.diag(torch.tensor([1.0, -1.0, -1.0]))):
        m = m.clone().requires_grad_(True)
        matrix_to_quat(m).sum().backward()
        assert torch.isfinite(m.grad).all()


def test_apply_pose_is_rotation_then_translation():
    pose = torch.tensor([1.0, 2.0, 3.0, S2, 0.0, 0.0, S2], dtype=torch.float64)  # t, then 90 deg about z
    out = apply_pose(pose, f64(1, 0, 0, 0, 0, 1).reshape(2, 3))
    assert torch.allclose(out, f64(1, 3, 3, 1, 2, 4).reshape(2, 3), atol=1e-12)
    # batched: (B, 7) poses with (B, N, 3) points; the identity pose changes nothing.
    poses = torch.stack([pose, torch.tensor(IDENTITY_POSE, dtype=torch.float64)])
    pts = torch.arange(12, dtype=torch.float64).reshape(2, 2, 3)
    out = apply_pose(poses, pts)
    assert out.shape == (2, 2, 3)
    assert torch.equal(out[1], pts[1])


def test_turn_assembly_quarter_turn_about_the_vertical():
    # Two parts: one at (2, 0, 0) unrotated, one at (0, 1, 0) turned 90 deg about z; the assembly is
    # turned 90 deg about y (x -> -z, z -> x) about the centre (1, 0, 0).
    q_y = f64(S2, 0, S2, 0)
    poses = torch.stack([f64(2, 0, 0, 1, 0, 0, 0), f64(0, 1, 0, S2, 0, 0, S2)])
    out = turn_assembly(poses, q_y, f64(1, 0, 0))
    # translations: (2,0,0) - c = (1,0,0) -> (0,0,-1) -> (1,0,-1); (0,1,0) - c = (-1,1,0) -> (0,1,1) -> (1,1,1)
    assert torch.allclose(out[:, :3], f64(1, 0, -1, 1, 1, 1).reshape(2, 3), atol=1e-12)
    assert torch.allclose(out[0, 3:], q_y, atol=1e-12)  # y-turn after the identity
    # every posed point moves as the whole assembly does: R (x - c) + c
    pts = torch.tensor([[[0.1, 0.2, 0.3], [-0.5, 0.0, 0.4]]], dtype=torch.float64).expand(2, 2, 3)
    turn = torch.tensor([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]], dtype=torch.float64)
    centre = f64(1, 0, 0)
    expected = (apply_pose(poses, pts) - centre) @ turn.T + centre
    assert torch.allclose(apply_pose(out, pts), expected, atol=1e-12)
    assert (out[:, 3] >= 0).all()


def test_quat_canonical_and_normalize():
    assert torch.allclose(quat_canonical(f64(-2, 0, 0, 0)), f64(1, 0, 0, 0))
    assert torch.allclose(quat_canonical(f64(-1, 1, -1, 1)), f64(0.5, -0.5, 0.5, -0.5))
    assert torch.allclose(quat_normalize(f64(0, 3, 0, 4)), f64(0, 0.6, 0, 0.8))
    assert torch.allclose(quat_conjugate(f64(1, 2, 3, 4)), f64(1, -2, -3, -4))


def test_random_quaternions_are_canonical_unit_and_seeded():
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    q1, q2 = random_quaternions(500, g1), random_quaternions(500, g2)
    assert q1.shape == (500, 4) and q1.dtype == torch.float32
    assert torch.equal(q1, q2)
    assert torch.allclose(q1.norm(dim=-1), torch.ones(500), atol=1e-6)
    assert (q1[:, 0] >= 0).all()
    # Uniform on S^3, w has density ~ sqrt(1 - w^2): E[|w|] = (1/3) / (pi/4) = 4 / (3 pi) = 0.4244.
    # (500 samples: standard error 0.01.)
    assert q1[:, 0].double().mean().item() == pytest.approx(4 / (3 * math.pi), abs=0.04)


# ---------------------------------------------------------------- properties


@SETTINGS
@given(quaternions())
def test_matrix_is_orthonormal_with_det_one(q):
    r = quat_to_matrix(q)
    assert torch.allclose(r @ r.T, torch.eye(3, dtype=torch.float64), atol=1e-12)
    assert torch.linalg.det(r).item() == pytest.approx(1.0, abs=1e-12)


@SETTINGS
@given(quaternions())
def test_quat_matrix_quat_round_trip(q):
    back = matrix_to_quat(quat_to_matrix(q))
    unit = quat_normalize(q)
    assert back[0] >= 0
    assert same_rotation(back, unit)
    assert torch.allclose(back, quat_canonical(q), atol=1e-9) or abs(unit[0].item()) < 1e-9


@SETTINGS
@given(st.floats(0, 1e-4), st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 0.1))
def test_matrix_to_quat_is_stable_near_half_turns(eps, axis):
    # Near 180 deg w ~ 0 and the trace branch would divide by ~0; the largest-component branch does not.
    q = axis_angle_to_quat(torch.tensor(axis, dtype=torch.float64), f64(math.pi - eps))
    back = matrix_to_quat(quat_to_matrix(q))
    assert same_rotation(back, q, atol=1e-9)
    assert torch.allclose(quat_to_matrix(back), quat_to_matrix(q), atol=1e-12)


@SETTINGS
@given(quaternions(), quaternions(), quaternions())
def test_multiply_is_associative_and_matches_matrix_product(a, b, c):
    a, b, c = quat_normalize(a), quat_normalize(b), quat_normalize(c)
    left, right = quat_multiply(quat_multiply(a, b), c), quat_multiply(a, quat_multiply(b, c))
    assert torch.allclose(left, right, atol=1e-12)
    product = quat_to_matrix(a) @ quat_to_matrix(b)
    assert torch.allclose(quat_to_matrix(quat_multiply(a, b)), product, atol=1e-12)


@SETTINGS
@given(quaternions())
def test_conjugate_is_the_inverse(q):
    q = quat_normalize(q)
    assert torch.allclose(quat_multiply(q, quat_conjugate(q)), f64(1, 0, 0, 0), atol=1e-12)
    assert torch.allclose(quat_to_matrix(quat_conjugate(q)), quat_to_matrix(q).T, atol=1e-12)


@SETTINGS
@given(quaternions(), points())
def test_rotate_equals_matrix_application(q, pts):
    expected = (quat_to_matrix(q) @ pts.T).T
    assert torch.allclose(quat_rotate(q, pts), expected, atol=1e-10)
    # Rotation by the quaternion sandwich q p q*, written out.
    pure = torch.cat([torch.zeros(len(pts), 1, dtype=torch.float64), pts], dim=1)
    u = quat_normalize(q).expand(len(pts), 4)
    sandwich = quat_multiply(quat_multiply(u, pure), quat_conjugate(u))[:, 1:]
    assert torch.allclose(quat_rotate(q, pts), sandwich, atol=1e-10)


@SETTINGS
@given(quaternions(), quaternions())
def test_geodesic_angle_is_symmetric_and_equals_matrix_angle(a, b):
    angle = geodesic_angle(a, b).item()
    assert angle == pytest.approx(geodesic_angle(b, a).item(), abs=1e-12)
    assert 0.0 <= angle <= math.pi + 1e-12
    rel = quat_to_matrix(a).T @ quat_to_matrix(b)
    cos = ((torch.trace(rel) - 1) / 2).clamp(-1, 1).item()
    # acos loses precision near 0 and pi; compare where it is well conditioned.
    if abs(cos) < 0.99:
        assert angle == pytest.approx(math.acos(cos), abs=1e-9)


def test_axis_aligned_rotations_are_the_24_turns_of_a_cube():
    table = axis_aligned_rotations()
    assert table.shape == (24, 4) and torch.equal(table[0], f64(1, 0, 0, 0))
    mats = quat_to_matrix(table)
    # every entry is 0 or +-1 (each axis goes to a signed axis), all 24 differ, all proper rotations
    assert torch.allclose(mats.abs().round(), mats.abs(), atol=1e-12)
    assert len({tuple(m.round().flatten().tolist()) for m in mats}) == 24
    assert torch.allclose(torch.linalg.det(mats), torch.ones(24, dtype=torch.float64))


def test_nearest_axis_aligned_by_hand():
    z, x = f64(0, 0, 1), f64(1, 0, 0)
    deg = math.pi / 180
    q = axis_angle_to_quat(torch.stack([z, x, z]), f64(100, -10, 50) * deg)  # (3, 4)
    nearest, angle = nearest_axis_aligned(q)
    # 100 deg about z is 10 deg from the quarter turn about z; -10 deg about x is 10 deg from the
    # identity; 50 deg about z is 40 deg from the quarter turn (50 from the identity)
    assert torch.allclose(nearest[0], f64(S2, 0, 0, S2), atol=1e-12)
    assert torch.allclose(nearest[1], f64(1, 0, 0, 0), atol=1e-12)
    assert torch.allclose(nearest[2], f64(S2, 0, 0, S2), atol=1e-12)
    assert torch.allclose(angle, f64(10 * deg, 10 * deg, 40 * deg), atol=1e-9)
