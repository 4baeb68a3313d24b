"""Part canonical frames, surface sampling and farthest point sampling (numpy).

A part's canonical frame (DESIGN section 2): origin at the centre of its bounding box in the PCA
frame, axes along the principal components sorted by decreasing extent, signs fixed by the third
moment (skew) of the points along each axis, right-handed. Where two principal variances are
nearly equal (a square leg, a square plate, a cube) PCA's axes in their plane are set by sampling
noise and its box can be up to sqrt(2) too large; there the axes are turned to the smallest-area
bounding rectangle in that plane. The canonical coordinates of a point
``x`` are ``(x - center) @ rotation``; ``rotation``'s columns are the axes in the input frame, so
``x = rotation @ x_canonical + center`` is the part's pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import fpsample
import numpy as np
from scipy.spatial import ConvexHull, QhullError

# Relative size below which a second extent counts as zero (a collinear part).
_DEGENERATE_RATIO = 1e-6
# Relative skew below which an axis sign is undecided by the third moment.
_SKEW_TOL = 1e-6
# Principal variances within this ratio count as equal (their plane gets a minimal-area rectangle).
# Boxes whose sides differ by 1.35x or more have variance ratios below 0.65 and keep PCA's axes.
_ISOTROPIC_RATIO = 0.8


class DegenerateGeometryError(ValueError):
    """The points or mesh cannot define a part (empty, non-finite, a single point, collinear)."""


@dataclass(frozen=True)
class CanonicalFrame:
    """A part's canonical frame in its input frame.

    center: (3,) bounding-box centre; rotation: (3, 3) with the axes as columns (det +1);
    extents: (3,) bounding-box sizes along the axes, decreasing.
    """

    center: np.ndarray
    rotation: np.ndarray
    extents: np.ndarray

    def to_canonical(self, points: np.ndarray) -> np.ndarray:
        """Input-frame points (..., 3) -> canonical coordinates (..., 3)."""
        return (points - self.center) @ self.rotation


def check_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    """Validate a point cloud of shape (N, 3) with N >= 1 and finite values; returns float64."""
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise DegenerateGeometryError(f"{name}: expected shape (N, 3), got {arr.shape}")
    if arr.shape[0] == 0:
        raise DegenerateGeometryError(f"{name}: no points")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise DegenerateGeometryError(f"{name}: expected real numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise DegenerateGeometryError(f"{name}: contains NaN or infinite coordinates")
    return arr


def canonical_frame(points: np.ndarray, name: str = "points") -> CanonicalFrame:
    """PCA canonical frame of a point cloud (N, 3). See the module docstring for the convention.

    Raises DegenerateGeometryError for empty, non-finite, single-point or collinear clouds; planar
    parts (one zero extent) are valid.
    """
    pts = check_points(points, name)
    mean = pts.mean(axis=0)
    centered = pts - mean
    scale = float(np.abs(centered).max())
    if scale == 0.0:
        raise DegenerateGeometryError(f"{name}: all {len(pts)} points are the same point")
    with np.errstate(over="ignore", invalid="ignore"):
        cov = centered.T @ centered / len(pts)
    if not np.isfinite(cov).all():  # squares past float64's range: eigh would fail to converge
        raise DegenerateGeometryError(f"{name}: coordinates up to {scale:.3g} from the part's centre are too large "
                                      f"to compute its frame (their squares overflow); rescale the part")
    try:
        variances, vecs = np.linalg.eigh(cov)
    except np.linalg.LinAlgError as e:
        raise DegenerateGeometryError(f"{name}: no canonical frame ({e})") from e
    vecs = _settle_isotropic_planes(centered, variances, vecs)
    proj = centered @ vecs
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    extents = hi - lo
    order = np.argsort(-extents, kind="stable")
    vecs, extents, lo, hi = vecs[:, order], extents[order], lo[order], hi[order]
    if extents[1] <= _DEGENERATE_RATIO * extents[0]:
        raise DegenerateGeometryError(f"{name}: the points are collinear (no canonical frame)")
    box_center_local = (lo + hi) / 2
    local = centered @ vecs - box_center_local
    signs = np.ones(3)
    for axis in range(2):
        skew = float(np.mean(local[:, axis] ** 3))
        if abs(skew) > _SKEW_TOL * max(extents[axis], 1e-300) ** 3:
            signs[axis] = np.sign(skew)
        else:
            # Symmetric along this axis: fall back to the sign of the mean of the coordinate
            # cubes weighted by distance to the axis (a deterministic tie-break).
            secondary = float(np.mean(local[:, axis] * np.abs(local[:, axis - 1])))
            signs[axis] = -1.0 if secondary < 0 else 1.0
    axes = vecs * signs
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    axes[:, 2] /= np.linalg.norm(axes[:, 2])
    center = mean + vecs @ box_center_local
    return CanonicalFrame(center=center, rotation=axes, extents=extents)


def _min_area_axes(uv: np.ndarray) -> np.ndarray:
    """Orthonormal basis (2, 2) (columns) of the smallest-area rectangle around 2-D points (N, 2).

    The rectangle has a side along an edge of the convex hull (rotating calipers); collinear
    points keep the identity.
    """
    try:
        hull = uv[ConvexHull(uv).vertices]
    except (QhullError, ValueError):
        return np.eye(2)
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.linalg.norm(edges, axis=1)
    u = edges[lengths > 0] / lengths[lengths > 0, None]
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    pu, pv = hull @ u.T, hull @ v.T
    area = (pu.max(axis=0) - pu.min(axis=0)) * (pv.max(axis=0) - pv.min(axis=0))
    best = int(np.argmin(area))
    return np.stack([u[best], v[best]], axis=1)


def _settle_isotropic_planes(centered: np.ndarray, variances: np.ndarray, vecs: np.ndarray) -> np.ndarray:
    """Turn the principal axes (columns of ``vecs``, ``variances`` ascending) within every plane of
    two nearly equal variances to that plane's smallest-area bounding rectangle."""
    near = [bool(variances[i] > _ISOTROPIC_RATIO * variances[i + 1]) for i in range(2)]
    if not any(near):
        return vecs
    # One such plane: solved exactly. All three variances alike: a few rounds over the three planes
    # (each round can only shrink the box).
    planes = [(1, 2)] if near == [False, True] else [(0, 1)] if near == [True, False] else [(1, 2), (0, 1),
                                                                                             (0, 2)] * 3
    vecs = vecs.copy()
    for i, j in planes:
        pair = vecs[:, [i, j]]
        vecs[:, [i, j]] = pair @ _min_area_axes(centered @ pair)
    return vecs


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas of the triangles ``faces`` (F, 3) over ``vertices`` (V, 3) -> (F,)."""
    tri = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator, name: str = "mesh"
) -> np.ndarray:
    """Area-weighted uniform samples on a triangle mesh's surface -> (n, 3) float64.

    vertices: (V, 3); faces: (F, 3) integer vertex indices. Raises DegenerateGeometryError for an
    empty mesh, non-finite vertices, out-of-range faces or zero total area.
    """
    verts = check_points(vertices, f"{name} vertices")
    tris = np.asarray(faces)
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        raise DegenerateGeometryError(f"{name}: expected faces of shape (F, 3) with F >= 1, got {tris.shape}")
    if not np.issubdtype(tris.dtype, np.integer):
        raise DegenerateGeometryError(f"{name}: faces must be integer vertex indices, got dtype {tris.dtype}")
    if n < 1:
        raise ValueError(f"{name}: the number of samples must be >= 1, got {n}")
    if tris.min() < 0 or tris.max() >= len(verts):
        raise DegenerateGeometryError(f"{name}: a face refers to a vertex that does not exist")
    areas = triangle_areas(verts, tris)
    total = float(areas.sum())
    if not total > 0.0:
        raise DegenerateGeometryError(f"{name}: the mesh has zero surface area")
    face_idx = rng.choice(len(tris), size=n, p=areas / total)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    tri = verts[tris[face_idx]]
    return tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])


def farthest_point_sampling(points: np.ndarray, n: int) -> np.ndarray:
    """Indices (n,) of ``n`` well-spread, distinct points of ``points`` (M, 3), M >= n, deterministic.

    Uses fpsample's bucket FPS (QuickFPS, a KD-tree of height up to 5): same coverage as exact FPS
    at a fraction of the cost. The indices are distinct and sorted (not in selection order). When
    the cloud has fewer than ``n`` distinct points, the indices not picked by FPS are filled with
    the lowest unused ones (copies of points already chosen).
    """
    pts = np.ascontiguousarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"farthest_point_sampling: expected points of shape (M, 3), got {pts.shape}")
    if n < 0 or n > len(pts):
        raise ValueError(f"cannot pick {n} points out of {len(pts)}")
    if n == len(pts):
        return np.arange(n, dtype=np.int64)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    # The bucket tree needs 2**h <= M; tiny clouds take a shallower tree.
    height = min(5, int(np.log2(len(pts))))
    idx = np.unique(np.asarray(fpsample.bucket_fps_kdline_sampling(pts, n, h=height, start_idx=0), np.int64))
    if len(idx) < n:
        unused = np.setdiff1d(np.arange(len(pts)), idx, assume_unique=True)
        idx = np.sort(np.concatenate([idx, unused[: n - len(idx)]]))
    return idx


def resample_points(points: np.ndarray, n: int) -> np.ndarray:
    """Exactly ``n`` points of a cloud (M, 3): FPS when M > n, every point then repeats when M < n."""
    pts = np.asarray(points)
    if len(pts) >= n:
        return pts[farthest_point_sampling(pts, n)]
    reps = np.resize(np.arange(len(pts)), n)
    return pts[np.sort(reps)]


def sample_mesh_points(
    vertices: np.ndarray,
    faces: np.ndarray,
    n: int,
    rng: np.random.Generator,
    oversample: int = 8,
    name: str = "mesh",
) -> np.ndarray:
    """``n`` evenly spread surface points of a mesh: ``oversample * n`` area-weighted samples, then FPS.

    -> (n, 3) float64.
    """
    dense = sample_surface(vertices, faces, n * oversample, rng, name)
    return dense[farthest_point_sampling(dense, n)]
