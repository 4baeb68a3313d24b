"""Unit quaternions and rotation matrices (torch, batched over leading dimensions).

Convention (DESIGN section 2): quaternions are scalar-first ``[w, x, y, z]``; a rotation acts on
column vectors, ``x' = R(q) @ x``; canonical quaternions have ``w >= 0``. All functions take and
return tensors with arbitrary leading batch dimensions ``(...)``.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor

_EPS = 1e-12


def quat_normalize(q: Tensor) -> Tensor:
    """Scale quaternions to unit length. ``q``: (..., 4) -> (..., 4)."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def quat_canonical(q: Tensor) -> Tensor:
    """Unit quaternion with a non-negative scalar part (``q`` and ``-q`` are the same rotation).

    ``q``: (..., 4) -> (..., 4).
    """
    q = quat_normalize(q)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_conjugate(q: Tensor) -> Tensor:
    """Conjugate ``[w, -x, -y, -z]`` (the inverse of a unit quaternion). (..., 4) -> (..., 4)."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``). (..., 4) x (..., 4) -> (..., 4)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def quat_to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices of (not necessarily unit) quaternions. (..., 4) -> (..., 3, 3)."""
    w, x, y, z = quat_normalize(q).unbind(-1)
    row0 = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], dim=-1)
    row1 = torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], dim=-1)
    row2 = torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def matrix_to_quat(matrix: Tensor) -> Tensor:
    """Canonical unit quaternions (``w >= 0``) of rotation matrices. (..., 3, 3) -> (..., 4).

    Uses the numerically stable branch (largest of w, x, y, z first) for every element.
    """
    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Squared magnitudes (times 4) of each component; the largest one is divided by safely.
    sq = torch.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], dim=-1
    ).clamp_min(0.0)
    # The chosen branch always has sq >= 1 (the four sum to 4); clamping before the square root
    # keeps the unchosen branches (sq = 0 at the identity or half turns) from making NaN gradients.
    denom = 2 * sq.clamp_min(1e-6).sqrt()
    # Candidate quaternions, one per choice of the largest component: (..., 4 candidates, 4).
    cand = torch.stack(
        [
            torch.stack([sq[..., 0], m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                         m[..., 1, 0] - m[..., 0, 1]], dim=-1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], sq[..., 1], m[..., 1, 0] + m[..., 0, 1],
                         m[..., 0, 2] + m[..., 2, 0]], dim=-1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1], sq[..., 2],
                         m[..., 2, 1] + m[..., 1, 2]], dim=-1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                         m[..., 2, 1] + m[..., 1, 2], sq[..., 3]], dim=-1),
        ],
        dim=-2,
    ) / denom[..., None]
    best = sq.argmax(dim=-1)
    q = torch.gather(cand, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    return quat_canonical(q)


def quat_rotate(q: Tensor, points: Tensor) -> Tensor:
    """Rotate points by quaternions. ``q``: (..., 4), ``points``: (..., N, 3) -> (..., N, 3)."""
    return points @ quat_to_matrix(q).transpose(-1, -2)


def apply_pose(pose: Tensor, points: Tensor) -> Tensor:
    """Map part-frame points to the assembled frame: ``x_world = R(q) @ x + t``.

    ``pose``: (..., 7) as ``[tx, ty, tz, qw, qx, qy, qz]``; ``points``: (..., N, 3) -> (..., N, 3).
    """
    return quat_rotate(pose[..., 3:], points) + pose[..., None, :3]


def turn_assembly(poses: Tensor, q: Tensor, centre: Tensor) -> Tensor:
    """Poses (P, 7) ``[t, q]`` of a whole assembly turned rigidly by the rotation ``q`` (4,) about
    the point ``centre`` (3,): every posed point ``x = R_i p + t_i`` moves to ``R(q) (x - c) + c``.
    Rotations become ``q * q_i`` (canonical, ``qw >= 0``) and translations ``R(q) (t_i - c) + c``."""
    turn = quat_to_matrix(q)
    t = (poses[:, :3] - centre) @ turn.T + centre
    return torch.cat([t, quat_canonical(quat_multiply(q.expand(len(poses), 4), poses[:, 3:]))], dim=1)


def axis_aligned_rotations(dtype=torch.float64) -> Tensor:
    """The 24 rotations that map the coordinate axes onto signed coordinate axes (the rotation
    group of a cube), as canonical quaternions (24, 4), identity first."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = torch.zeros(3, 3, dtype=torch.float64)
            for row, (col, sign) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = sign
            if torch.linalg.det(m) > 0:
                mats.append(m)
    return quat_canonical(matrix_to_quat(torch.stack(mats))).to(dtype)


def nearest_axis_aligned(q: Tensor) -> tuple[Tensor, Tensor]:
    """Per rotation ``q`` (..., 4): the nearest of the 24 :func:`axis_aligned_rotations` (..., 4)
    (canonical) and the angle to it in radians (...), at most about 62.8 degrees."""
    table = axis_aligned_rotations(q.dtype).to(q.device)
    # |<q, a>| = cos(angle / 2): the largest absolute dot product is the nearest rotation
    dots = (quat_normalize(q)[..., None, :] * table).sum(-1).abs()  # (..., 24)
    nearest = table[dots.argmax(-1)]
    return nearest, geodesic_angle(q, nearest)


def geodesic_angle(q1: Tensor, q2: Tensor) -> Tensor:
    """Angle in radians of the rotation taking ``q1`` to ``q2``, in [0, pi]. (..., 4) x2 -> (...).

    Computed as ``2 atan2(|r_xyz|, |r_w|)`` of the relative rotation ``r = conj(q1) q2``: accurate
    for small angles (``2 acos`` loses them in float32) and with a finite gradient at zero.
    """
    r = quat_multiply(quat_conjugate(quat_normalize(q1)), quat_normalize(q2))
    return 2 * torch.atan2(r[..., 1:].norm(dim=-1), r[..., 0].abs())


def random_quaternions(n: int, generator: torch.Generator | None = None, dtype=torch.float32) -> Tensor:
    """Uniformly distributed canonical unit quaternions (Shoemake's method). -> (n, 4)."""
    u = torch.rand(n, 3, generator=generator, dtype=torch.float64)
    a, b = (1 - u[:, 0]).sqrt(), u[:, 0].sqrt()
    t1, t2 = 2 * math.pi * u[:, 1], 2 * math.pi * u[:, 2]
    q = torch.stack([b * torch.cos(t2), a * torch.sin(t1), a * torch.cos(t1), b * torch.sin(t2)], dim=-1)
    return quat_canonical(q).to(dtype)


def axis_angle_to_quat(axis: Tensor, angle: Tensor) -> Tensor:
    """Quaternion of a rotation by ``angle`` (radians) about ``axis``. (..., 3), (...) -> (..., 4)."""
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    half = angle[..., None] / 2
    return torch.cat([torch.cos(half), torch.sin(half) * axis], dim=-1)


IDENTITY_POSE = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
