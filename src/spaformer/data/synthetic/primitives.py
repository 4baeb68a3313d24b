"""Parametric triangle-mesh primitives for the synthetic benchmark (numpy, pure functions).

Frames: right-handed, y up (DESIGN section 2); units are arbitrary (metres by habit: the shape is
normalised later by :func:`spaformer.data.record.build_assembly`). Every builder returns a
:class:`Mesh` placed at a given centre; meshes are only sampled (never rendered), so surfaces may
be open (a lamp shade, a bowl wall) and degenerate zero-area triangles (the poles of a lathe) are
harmless: area-weighted sampling never picks them.

Builders: :func:`box`, :func:`lathe` (surfaces of revolution about y, optionally a sector),
:func:`cylinder`, :func:`frustum`, :func:`disc`, :func:`ring`, :func:`sphere`, :func:`ellipsoid`,
:func:`torus`, :func:`tube` (a circle swept along a polyline: bent tubes, handles, headbands),
:func:`prism` (a convex polygon extruded), :func:`grid_extrusion` (an orthogonal polygon with
holes, extruded: frames, U and L shapes, panels with cut-outs), and path helpers :func:`arc_points`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Vec3 = Sequence[float] | np.ndarray


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64 vertex indices."""

    vertices: np.ndarray
    faces: np.ndarray

    def moved(self, t: Vec3) -> Mesh:
        """The mesh translated by ``t`` (3,)."""
        return Mesh(self.vertices + np.asarray(t, dtype=np.float64), self.faces)

    def rotated(self, rotation: np.ndarray, about: Vec3 = (0.0, 0.0, 0.0)) -> Mesh:
        """The mesh rotated by the (3, 3) matrix ``rotation`` about the point ``about``."""
        c = np.asarray(about, dtype=np.float64)
        return Mesh((self.vertices - c) @ np.asarray(rotation, dtype=np.float64).T + c, self.faces)

    def scaled(self, s: float | Vec3, about: Vec3 = (0.0, 0.0, 0.0)) -> Mesh:
        """The mesh scaled by ``s`` (scalar or per-axis (3,)) about ``about``."""
        c = np.asarray(about, dtype=np.float64)
        return Mesh((self.vertices - c) * np.asarray(s, dtype=np.float64) + c, self.faces)

    def mirrored(self, axis: int) -> Mesh:
        """The mesh mirrored across the plane ``x_axis = 0`` (faces re-wound)."""
        v = self.vertices.copy()
        v[:, axis] *= -1
        return Mesh(v, self.faces[:, ::-1].copy())

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounding box ``[min, max]``."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def merge(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh made of several (a part built from several primitives)."""
    if not meshes:
        raise ValueError("merge: no meshes given")
    verts, faces, off = [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        faces.append(m.faces + off)
        off += len(m.vertices)
    return Mesh(np.concatenate(verts), np.concatenate(faces))


def rotation(axis: str, angle: float) -> np.ndarray:
    """(3, 3) right-handed rotation by ``angle`` radians about the world axis ``"x"``, ``"y"`` or ``"z"``."""
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)
    raise ValueError(f"rotation axis must be 'x', 'y' or 'z', got {axis!r}")


def align_y(direction: Vec3) -> np.ndarray:
    """(3, 3) rotation taking the +y axis onto ``direction`` (3,) (any length > 0)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(y, d)
    c = float(y @ d)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    if c < -0.99:
        # Rodrigues' 1 / (1 + c) loses digits as d nears -y (1.7e-7 off at d = (1e-5, -1, 0)):
        # turn y onto -y by a half turn about x, then -y onto d, i.e. y onto -d, from far away.
        return align_y(-d) @ np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def box(size: Vec3, center: Vec3 = (0.0, 0.0, 0.0)) -> Mesh:
    """Axis-aligned box of extents ``size`` (3,) centred at ``center``: 8 vertices, 12 triangles."""
    s = np.asarray(size, dtype=np.float64) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],  # x- / x+
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],  # y- / y+
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],  # z- / z+
        ],
        dtype=np.int64,
    )
    return Mesh(corners * s + np.asarray(center, dtype=np.float64), faces)


def box_between(lo: Vec3, hi: Vec3) -> Mesh:
    """Axis-aligned box spanning the corners ``lo`` and ``hi`` (3,)."""
    lo_, hi_ = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return box(np.abs(hi_ - lo_), (lo_ + hi_) / 2)


def lathe(
    radii: Sequence[float] | np.ndarray,
    heights: Sequence[float] | np.ndarray,
    sections: int = 24,
    theta: tuple[float, float] | None = None,
    center: Vec3 = (0.0, 0.0, 0.0),
) -> Mesh:
    """Surface of revolution of the profile ``(radii[k], heights[k])`` about the y axis.

    The profile is a polyline in the (r, y) half-plane; a point with r = 0 closes the surface
    there (a pole). ``theta = (t0, t1)`` sweeps only that sector (radians, 0 at +x, pi/2 at +z);
    the full turn by default. ``center`` is where the axis point y = 0 goes.
    """
    r = np.asarray(radii, dtype=np.float64)
    h = np.asarray(heights, dtype=np.float64)
    if r.ndim != 1 or r.shape != h.shape or len(r) < 2:
        raise ValueError(
            f"lathe: radii and heights must be equal-length 1-D profiles of >= 2 points, "
            f"got {r.shape} and {h.shape}"
        )
    full = theta is None
    t0, t1 = (0.0, 2 * np.pi) if full else theta
    n_ang = sections if full else sections + 1
    ang = t0 + (t1 - t0) * np.arange(n_ang) / sections
    k = len(r)
    verts = np.stack(
        [
            np.outer(r, np.cos(ang)).ravel(),
            np.repeat(h, n_ang),
            np.outer(r, np.sin(ang)).ravel(),
        ],
        axis=1,
    )
    faces = _ring_strip_faces(k, n_ang, sections)
    return Mesh(verts + np.asarray(center, dtype=np.float64), faces)


def _ring_strip_faces(n_rings: int, ring_size: int, cells: int) -> np.ndarray:
    """Triangles (2 * (n_rings - 1) * cells, 3) joining consecutive rings of ``ring_size`` vertices
    stored ring after ring; ``cells`` quads per ring pair (``cells == ring_size`` closes the ring)."""
    rows = np.arange(n_rings - 1)[:, None]
    cols = np.arange(cells)[None, :]
    a = rows * ring_size + cols
    b = rows * ring_size + (cols + 1) % ring_size
    c, d = a + ring_size, b + ring_size
    return np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    ).astype(np.int64)


def frustum(
    r_bottom: float,
    r_top: float,
    height: float,
    center: Vec3 = (0.0, 0.0, 0.0),
    sections: int = 24,
    caps: bool = True,
) -> Mesh:
    """Closed (``caps``) or open truncated cone along y, centred at ``center``."""
    hh = height / 2
    if caps:
        return lathe([0.0, r_bottom, r_top, 0.0], [-hh, -hh, hh, hh], sections, center=center)
    return lathe([r_bottom, r_top], [-hh, hh], sections, center=center)


def cylinder(
    radius: float,
    height: float,
    center: Vec3 = (0.0, 0.0, 0.0),
    axis: Vec3 = (0.0, 1.0, 0.0),
    sections: int = 24,
    caps: bool = True,
) -> Mesh:
    """Cylinder of ``radius`` and ``height`` along ``axis`` (default y), centred at ``center``."""
    m = frustum(radius, radius, height, sections=sections, caps=caps)
    return m.rotated(align_y(axis)).moved(center)


def rod(a: Vec3, b: Vec3, radius: float, sections: int = 12) -> Mesh:
    """Closed cylinder from point ``a`` to point ``b`` (3,)."""
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return cylinder(radius, float(np.linalg.norm(b_ - a_)), (a_ + b_) / 2, b_ - a_, sections)


def disc(
    radius: float,
    thickness: float,
    center: Vec3 = (0.0, 0.0, 0.0),
    axis: Vec3 = (0.0, 1.0, 0.0),
    sections: int = 32,
) -> Mesh:
    """A flat closed cylinder (a table top, a clock face), its normal along ``axis``."""
    return cylinder(radius, thickness, center, axis, sections)


def ring(
    r_inner: float,
    r_outer: float,
    height: float,
    center: Vec3 = (0.0, 0.0, 0.0),
    axis: Vec3 = (0.0, 1.0, 0.0),
    sections: int = 32,
) -> Mesh:
    """A washer / short pipe: annulus of radii ``r_inner`` < ``r_outer`` extruded by ``height``."""
    hh = height / 2
    m = lathe([r_inner, r_outer, r_outer, r_inner, r_inner], [-hh, -hh, hh, hh, -hh], sections)
    return m.rotated(align_y(axis)).moved(center)


def ellipsoid(radii: Vec3, center: Vec3 = (0.0, 0.0, 0.0), sections: int = 20, rings: int = 10) -> Mesh:
    """Ellipsoid with semi-axes ``radii`` (x, y, z) centred at ``center``."""
    phi = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
    m = lathe(np.cos(phi), np.sin(phi), sections)
    return m.scaled(radii).moved(center)


def sphere(radius: float, center: Vec3 = (0.0, 0.0, 0.0), sections: int = 20, rings: int = 10) -> Mesh:
    """Sphere of ``radius`` centred at ``center``."""
    return ellipsoid((radius, radius, radius), center, sections, rings)


def torus(
    major: float,
    minor: float,
    center: Vec3 = (0.0, 0.0, 0.0),
    axis: Vec3 = (0.0, 1.0, 0.0),
    sections: int = 32,
    tube_sections: int = 12,
    theta: tuple[float, float] | None = None,
) -> Mesh:
    """Torus (or a sector of it) of ``major`` radius around ``axis`` and tube radius ``minor``."""
    phi = np.linspace(0, 2 * np.pi, tube_sections + 1)
    m = lathe(major + minor * np.cos(phi), minor * np.sin(phi), sections, theta=theta)
    return m.rotated(align_y(axis)).moved(center)


def tube(path: Sequence[Vec3] | np.ndarray, radius: float, sections: int = 12, caps: bool = True) -> Mesh:
    """A circle of ``radius`` swept along the polyline ``path`` (K, 3), K >= 2 (parallel transport)."""
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise ValueError(f"tube: path must be (K, 3) with K >= 2, got {p.shape}")
    tang = np.gradient(p, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True).clip(min=1e-12)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tang[0], ref)
    normal /= np.linalg.norm(normal)
    ang = 2 * np.pi * np.arange(sections) / sections
    rings = []
    for k in range(len(p)):
        normal = normal - (normal @ tang[k]) * tang[k]
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tang[k], normal)
        rings.append(p[k] + radius * (np.outer(np.cos(ang), normal) + np.outer(np.sin(ang), binormal)))
    verts = np.concatenate(rings)
    faces = [_ring_strip_faces(len(p), sections, sections)]
    if caps:
        n = len(verts)
        verts = np.concatenate([verts, p[[0, -1]]])
        ring0 = np.arange(sections)
        ring1 = (len(p) - 1) * sections + ring0
        faces.append(np.stack([np.full(sections, n), (ring0 + 1) % sections, ring0], -1))
        faces.append(np.stack([np.full(sections, n + 1), ring1, ring1 - ring0 + (ring0 + 1) % sections], -1))
    return Mesh(verts, np.concatenate(faces).astype(np.int64))


def arc_points(
    center: Vec3, radius: float, start: float, stop: float, plane: str = "xy", n: int = 16
) -> np.ndarray:
    """(n, 3) points on a circular arc of ``radius`` around ``center`` from angle ``start`` to ``stop``.

    ``plane`` names the two world axes the arc lies in; angle 0 points along the first one.
    """
    axes = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2), "zy": (2, 1)}
    if plane not in axes:
        raise ValueError(f"arc_points: plane must be one of {sorted(axes)}, got {plane!r}")
    i, j = axes[plane]
    t = np.linspace(start, stop, n)
    out = np.tile(np.asarray(center, dtype=np.float64), (n, 1))
    out[:, i] += radius * np.cos(t)
    out[:, j] += radius * np.sin(t)
    return out


def prism(
    polygon: Sequence[Sequence[float]] | np.ndarray, depth: float, center: Vec3 = (0.0, 0.0, 0.0)
) -> Mesh:
    """A convex polygon (K, 2) in the xy plane (counter-clockwise) extruded by ``depth`` along z.

    The polygon's own coordinates are kept (shifted by ``center``); z spans ``center_z +- depth/2``.
    Non-convex polygons are not supported (the caps are fans).
    """
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise ValueError(f"prism: polygon must be (K, 2) with K >= 3, got {poly.shape}")
    k = len(poly)
    front = np.column_stack([poly, np.full(k, depth / 2)])
    back = np.column_stack([poly, np.full(k, -depth / 2)])
    verts = np.concatenate([front, back])
    idx = np.arange(k)
    nxt = (idx + 1) % k
    sides = np.concatenate([np.stack([idx, nxt, nxt + k], -1), np.stack([idx, nxt + k, idx + k], -1)])
    fan = np.stack([np.zeros(k - 2, np.int64), idx[1:-1], idx[2:]], -1)
    faces = np.concatenate([sides, fan, fan[:, ::-1] + k])
    return Mesh(verts + np.asarray(center, dtype=np.float64), faces.astype(np.int64))


def grid_extrusion(
    us: Sequence[float] | np.ndarray,
    vs: Sequence[float] | np.ndarray,
    filled: np.ndarray,
    depth: float,
    axes: tuple[int, int] = (0, 1),
    center: Vec3 = (0.0, 0.0, 0.0),
) -> Mesh:
    """An orthogonal polygon (a union of grid cells, holes allowed) extruded into one closed solid.

    ``us`` (nu+1,) and ``vs`` (nv+1,) are increasing cell edges; ``filled`` (nu, nv) bool marks the
    cells of the polygon: cell (i, j) spans ``[us[i], us[i+1]] x [vs[j], vs[j+1]]``. The solid spans
    ``+- depth / 2`` along the third axis. ``axes``: the world axes that the polygon's u and v
    coordinates run along (e.g. ``(2, 1)``: u along z, v along y, extruded along x); ``center`` is
    added to every vertex. Only the outer surface is built (no wall between two filled cells), so a
    U, an L, a frame or a panel with a cut-out is sampled on its real surface only.
    """
    u = np.asarray(us, dtype=np.float64)
    v = np.asarray(vs, dtype=np.float64)
    f = np.asarray(filled, dtype=bool)
    if u.ndim != 1 or v.ndim != 1 or f.shape != (len(u) - 1, len(v) - 1):
        raise ValueError(
            f"grid_extrusion: filled must be (len(us) - 1, len(vs) - 1), got {f.shape} for "
            f"{len(u)} and {len(v)} edges"
        )
    if (np.diff(u) <= 0).any() or (np.diff(v) <= 0).any():
        raise ValueError("grid_extrusion: cell edges must be strictly increasing")
    if not f.any() or depth <= 0:
        raise ValueError("grid_extrusion: no filled cell or a depth <= 0")
    w = 3 - axes[0] - axes[1]
    if sorted((axes[0], axes[1], w)) != [0, 1, 2]:
        raise ValueError(f"grid_extrusion: axes must be two different world axes, got {axes}")
    h = depth / 2
    quads: list[list[tuple[float, float, float]]] = []
    nu, nv = f.shape

    def empty(i: int, j: int) -> bool:
        return not (0 <= i < nu and 0 <= j < nv and f[i, j])

    for i, j in zip(*np.nonzero(f), strict=True):
        u0, u1, v0, v1 = u[i], u[i + 1], v[j], v[j + 1]
        quads.append([(u0, v0, h), (u1, v0, h), (u1, v1, h), (u0, v1, h)])
        quads.append([(u0, v0, -h), (u0, v1, -h), (u1, v1, -h), (u1, v0, -h)])
        if empty(i - 1, j):
            quads.append([(u0, v0, -h), (u0, v0, h), (u0, v1, h), (u0, v1, -h)])
        if empty(i + 1, j):
            quads.append([(u1, v0, -h), (u1, v1, -h), (u1, v1, h), (u1, v0, h)])
        if empty(i, j - 1):
            quads.append([(u0, v0, -h), (u1, v0, -h), (u1, v0, h), (u0, v0, h)])
        if empty(i, j + 1):
            quads.append([(u0, v1, -h), (u0, v1, h), (u1, v1, h), (u1, v1, -h)])
    local = np.asarray(quads, dtype=np.float64).reshape(-1, 3)
    verts = np.empty_like(local)
    verts[:, axes[0]], verts[:, axes[1]], verts[:, w] = local[:, 0], local[:, 1], local[:, 2]
    base = 4 * np.arange(len(quads))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]]).astype(np.int64)
    return Mesh(verts + np.asarray(center, dtype=np.float64), faces)
