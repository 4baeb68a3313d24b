"""The in-memory record of one shape (:class:`Assembly`) and the one function that builds it.

Every importer (synthetic, PartNet, DGL, SPAFormer HDF5, mesh folders, ShapeAssembly) turns its
parts into world-frame point clouds and calls :func:`build_assembly`, so canonical frames, the scale
rule, groups, reflection flags and contacts are computed one way (DESIGN section 2).

Frames: a part's ``points`` are in its canonical frame; ``poses[i] = [t, q]`` maps them to the
normalised assembled shape, ``x = R(q) @ p + t``. The normalised shape relates to the source's
frame by ``x_source = x / scale + center``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from spaformer.data import groups as groups_mod
from spaformer.geometry.frames import canonical_frame, resample_points
from spaformer.geometry.rotation import apply_pose, matrix_to_quat

DEFAULT_MAX_PARTS = 20
DEFAULT_POINTS_PER_PART = 1000


class InvalidAssemblyError(ValueError):
    """An assembly record (or the input it is built from) is malformed."""


@dataclass(frozen=True)
class BuildConfig:
    """Parameters of :func:`build_assembly`."""

    n_points: int = DEFAULT_POINTS_PER_PART
    max_parts: int = DEFAULT_MAX_PARTS
    group_tolerance: float = groups_mod.GROUP_TOLERANCE
    sym_tolerance: float = groups_mod.SYM_TOLERANCE
    contact_threshold: float = groups_mod.CONTACT_THRESHOLD

    def __post_init__(self) -> None:
        if self.n_points < 1:
            raise ValueError(f"n_points must be >= 1, got {self.n_points}")
        if self.max_parts < 1:
            raise ValueError(f"max_parts must be >= 1, got {self.max_parts}")


@dataclass(frozen=True, eq=False)
class Assembly:
    """One shape: P parts of N points each.

    points: (P, N, 3) float32 canonical part points.
    poses: (P, 7) float32 ``[tx, ty, tz, qw, qx, qy, qz]``, unit quaternions with ``qw >= 0``.
    sem_labels: P semantic labels (strings; "" when the source has none).
    geo_ids: (P,) int32 geometric group of every part (0..M-1).
    sym: (P, 3) bool per-axis mirror symmetry in the canonical frame.
    contacts: (K, 5) float32 rows ``[i, j, x, y, z]``: the point of part i nearest to part j, in
        i's canonical frame; both (i, j) and (j, i) appear.
    given_order: (P,) int64 permutation from the source (e.g. a manual), or None.
    scale, center: the normalisation, ``x_source = x / scale + center``.
    part_names: optional per-part names from the source (file names, PartNet node names).
    """

    shape_id: str
    category: str
    points: np.ndarray
    poses: np.ndarray
    sem_labels: tuple[str, ...]
    geo_ids: np.ndarray
    sym: np.ndarray
    contacts: np.ndarray
    given_order: np.ndarray | None = None
    scale: float = 1.0
    center: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    part_names: tuple[str, ...] | None = None

    @property
    def num_parts(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_points(self) -> int:
        return int(self.points.shape[1])

    def assembled_points(self) -> np.ndarray:
        """Parts posed by their GT poses in the normalised shape frame: (P, N, 3) float32."""
        posed = apply_pose(torch.from_numpy(self.poses), torch.from_numpy(self.points))
        return posed.numpy()

    def validate(self) -> Assembly:
        """Check every field's shape, dtype and value range; raise InvalidAssemblyError naming it."""
        validate_assembly(self)
        return self


def _fail(shape_id: str, msg: str) -> None:
    raise InvalidAssemblyError(f"shape {shape_id!r}: {msg}")


def validate_assembly(a: Assembly) -> None:
    """Raise InvalidAssemblyError with the shape id and the field at fault if ``a`` is malformed."""
    sid = a.shape_id
    if not isinstance(a.shape_id, str) or not a.shape_id:
        raise InvalidAssemblyError(f"shape id must be a non-empty string, got {a.shape_id!r}")
    if not isinstance(a.category, str) or not a.category:
        _fail(sid, f"category must be a non-empty string, got {a.category!r}")
    pts = a.points
    if not isinstance(pts, np.ndarray) or pts.ndim != 3 or pts.shape[2] != 3 or pts.dtype != np.float32:
        _fail(sid, f"points must be a float32 array (P, N, 3), got {getattr(pts, 'dtype', type(pts))} "
                   f"{getattr(pts, 'shape', '')}")
    p, n = pts.shape[0], pts.shape[1]
    if p == 0 or n == 0:
        _fail(sid, f"points must hold at least one part of at least one point, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        _fail(sid, "points contain NaN or infinite values")
    checks = [
        ("poses", a.poses, (p, 7), np.float32),
        ("geo_ids", a.geo_ids, (p,), np.int32),
        ("sym", a.sym, (p, 3), np.bool_),
    ]
    for name, arr, shape, dtype in checks:
        if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != dtype:
            _fail(sid, f"{name} must be {np.dtype(dtype).name} of shape {shape}, got "
                       f"{getattr(arr, 'dtype', type(arr))} {getattr(arr, 'shape', '')}")
    if not np.isfinite(a.poses).all():
        _fail(sid, "poses contain NaN or infinite values")
    qn = np.linalg.norm(a.poses[:, 3:], axis=1)
    if np.abs(qn - 1).max() > 1e-3:
        _fail(sid, f"pose quaternions must have unit norm (worst norm {qn[np.abs(qn - 1).argmax()]:.4f})")
    if (a.poses[:, 3] < -1e-6).any():
        _fail(sid, "pose quaternions must have qw >= 0")
    if len(a.sem_labels) != p or not all(isinstance(s, str) for s in a.sem_labels):
        _fail(sid, f"sem_labels must be {p} strings, got {len(a.sem_labels)}")
    if a.geo_ids.min() < 0 or a.geo_ids.max() >= p:
        _fail(sid, f"geo_ids must lie in [0, {p - 1}], got range [{a.geo_ids.min()}, {a.geo_ids.max()}]")
    c = a.contacts
    if not isinstance(c, np.ndarray) or c.ndim != 2 or c.shape[1] != 5 or c.dtype != np.float32:
        _fail(sid, f"contacts must be float32 of shape (K, 5), got {getattr(c, 'dtype', type(c))} "
                   f"{getattr(c, 'shape', '')}")
    if len(c):
        ij = c[:, :2]
        if not np.isfinite(c).all() or (ij != np.round(ij)).any() or ij.min() < 0 or ij.max() >= p:
            _fail(sid, f"contact part indices must be integers in [0, {p - 1}] and points finite")
        if (ij[:, 0] == ij[:, 1]).any():
            _fail(sid, "a contact pairs a part with itself")
    if a.given_order is not None:
        validate_order(a.given_order, p, f"shape {sid!r} given_order")
    if not (np.isfinite(a.scale) and a.scale > 0):
        _fail(sid, f"scale must be a positive number, got {a.scale}")
    center = np.asarray(a.center)
    if center.shape != (3,) or not np.issubdtype(center.dtype, np.floating) or not np.isfinite(center).all():
        _fail(sid, f"center must be 3 finite floats, got {center.dtype} {center.shape}")
    if a.part_names is not None and len(a.part_names) != p:
        _fail(sid, f"part_names must have {p} entries, got {len(a.part_names)}")


def validate_order(order: Sequence[int] | np.ndarray, num_parts: int, name: str = "order") -> np.ndarray:
    """Check that ``order`` is a permutation of 0..num_parts-1; return it as int64 (P,)."""
    arr = np.asarray(order)
    if arr.ndim != 1 or not (np.issubdtype(arr.dtype, np.integer) or arr.size == 0):
        raise InvalidAssemblyError(f"{name}: expected a 1-D list of integer part indices, got {arr.dtype} "
                                   f"{arr.shape}")
    if len(arr) != num_parts:
        raise InvalidAssemblyError(f"{name}: has {len(arr)} entries for {num_parts} parts")
    seen = np.zeros(num_parts, dtype=bool)
    for v in arr.tolist():
        if not 0 <= v < num_parts:
            raise InvalidAssemblyError(f"{name}: part index {v} is out of range [0, {num_parts - 1}]")
        if seen[v]:
            raise InvalidAssemblyError(f"{name}: part {v} appears more than once")
        seen[v] = True
    return arr.astype(np.int64)


def build_assembly(
    part_points: Sequence[np.ndarray],
    *,
    shape_id: str,
    category: str,
    sem_labels: Sequence[str] | None = None,
    given_order: Sequence[int] | None = None,
    part_names: Sequence[str] | None = None,
    config: BuildConfig = BuildConfig(),
) -> Assembly:
    """Build the record of one shape from its parts' point clouds in the assembled pose.

    part_points: P arrays (M_i, 3) of points of each part in the source's assembled frame (any
    scale); each is resampled to ``config.n_points`` (FPS, or repetition when M_i is smaller).
    sem_labels: semantic label per part (groups require equal labels); None when the source has
    none. Raises InvalidAssemblyError / DegenerateGeometryError naming the shape and part at fault.
    """
    p = len(part_points)
    if p == 0:
        raise InvalidAssemblyError(f"shape {shape_id!r}: has no parts")
    if p > config.max_parts:
        raise InvalidAssemblyError(f"shape {shape_id!r}: has {p} parts, more than the limit of "
                                   f"{config.max_parts}")
    labels = tuple(sem_labels) if sem_labels is not None else ("",) * p
    if len(labels) != p:
        raise InvalidAssemblyError(f"shape {shape_id!r}: {len(labels)} labels for {p} parts")
    if part_names is not None and len(part_names) != p:
        raise InvalidAssemblyError(f"shape {shape_id!r}: {len(part_names)} part names for {p} parts")
    frames, world = [], []
    for i, pts in enumerate(part_points):
        name = f"shape {shape_id!r} part {i}" + (f" ({part_names[i]})" if part_names else "")
        frames.append(canonical_frame(pts, name))
        world.append(resample_points(np.asarray(pts, dtype=np.float64), config.n_points))
    world_arr = np.stack(world)  # (P, N, 3)
    flat = world_arr.reshape(-1, 3)
    center = (flat.min(axis=0) + flat.max(axis=0)) / 2
    scale = 1.0 / max(float(f.extents[0]) for f in frames)
    canon = np.stack([f.to_canonical(w) for f, w in zip(frames, world_arr, strict=True)]) * scale
    extents = np.stack([f.extents for f in frames]) * scale
    rot = torch.from_numpy(np.stack([f.rotation for f in frames]))
    quats = matrix_to_quat(rot).numpy()
    trans = (np.stack([f.center for f in frames]) - center) * scale
    poses = np.concatenate([trans, quats], axis=1).astype(np.float32)
    canon32 = canon.astype(np.float32)
    assembled = apply_pose(torch.from_numpy(poses).double(), torch.from_numpy(canon32).double()).numpy()
    has_labels = sem_labels is not None and any(labels)
    geo_ids = groups_mod.geometric_groups(extents, labels if has_labels else None, config.group_tolerance)
    sym = groups_mod.group_consensus_flags(groups_mod.reflection_flags(canon32, config.sym_tolerance), geo_ids)
    contacts = groups_mod.contact_rows(canon32, assembled, config.contact_threshold)
    order = None
    if given_order is not None:
        order = validate_order(given_order, p, f"shape {shape_id!r} given order")
    asm = Assembly(
        shape_id=shape_id,
        category=category,
        points=canon32,
        poses=poses,
        sem_labels=labels,
        geo_ids=geo_ids.astype(np.int32),
        sym=sym.astype(bool),
        contacts=contacts,
        given_order=order,
        scale=scale,
        center=center.astype(np.float32),
        part_names=tuple(part_names) if part_names is not None else None,
    )
    return asm.validate()
