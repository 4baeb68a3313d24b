"""Hand-made shapes and batches for the scoring tests (exact points, poses, groups and contacts).

Tests get the helpers through the ``hm`` fixture (a conftest cannot be imported by name under
``--import-mode=importlib``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import pytest
import torch

from spaformer.data.batch import AssemblyBatch
from spaformer.data.loader import Sample, collate

IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)


def pose(t=(0.0, 0.0, 0.0), q=IDENTITY_Q) -> list[float]:
    return [*map(float, t), *map(float, q)]


def quat_about(axis: Sequence[float], degrees: float) -> tuple[float, float, float, float]:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    h = math.radians(degrees) / 2
    return (math.cos(h), *(math.sin(h) * a))


def cube_corners(size: float = 1.0) -> np.ndarray:
    """The 8 corners of an axis-aligned cube of edge ``size`` centred at the origin. (8, 3)."""
    return np.asarray(list(itertools.product((-size / 2, size / 2), repeat=3)), dtype=np.float32)


def box_grid(extents: Sequence[float], k: int = 3) -> np.ndarray:
    """A symmetric grid of points on the surface of a centred box (mirror-symmetric on every axis)."""
    e = np.asarray(extents, dtype=np.float64) / 2
    lin = np.linspace(-1.0, 1.0, k)
    pts = {tuple(np.round(np.array(p) * e, 9)) for p in itertools.product(lin, repeat=3)
           if np.isclose(np.abs(p), 1.0).any()}
    return np.asarray(sorted(pts), dtype=np.float32)


def shape(
    points: Sequence[np.ndarray] | np.ndarray,
    poses: Sequence[Sequence[float]],
    geo_ids: Sequence[int] | None = None,
    sym: Sequence[Sequence[bool]] | None = None,
    contacts: Sequence[Sequence[float]] = (),
    shape_id: str = "s",
    category: str = "Cat",
    index: int = 0,
) -> Sample:
    """One shape in assembly order (slot k = part k); parts default to singleton groups, no sym."""
    pts = np.stack([np.asarray(p, dtype=np.float32) for p in points])
    p = len(pts)
    geo = np.asarray(geo_ids if geo_ids is not None else range(p), dtype=np.int64)
    return Sample(
        points=pts,
        input_points=pts,
        input_geo_ids=geo,
        poses=np.asarray(poses, dtype=np.float32).reshape(p, 7),
        geo_ids=geo,
        sym=np.asarray(sym if sym is not None else [[False] * 3] * p, dtype=bool),
        contacts=np.asarray(contacts, dtype=np.float32).reshape(-1, 5),
        order=np.arange(p, dtype=np.int64),
        index=index,
        shape_id=shape_id,
        category=category,
    )


def batch_of(*samples: Sample) -> AssemblyBatch:
    return collate(list(samples))


def poses_tensor(rows: Sequence[Sequence[float]]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


LEG = (0.1, 0.5, 0.1)
SEAT = (1.0, 0.1, 0.4)
LEG_X = (-0.4, 0.2)  # not mirror images of each other across the seat's centre


def bench(legs_first: bool = False, shape_id: str = "bench", index: int = 0) -> Sample:
    """A seat on two identical legs (one geometric group), with the four contact rows.

    Slots: seat, leg1, leg2 (or leg1, leg2, seat with ``legs_first``, making the legs group 0).
    GT: seat at (0, 0.05, 0); legs at (x, -0.25, 0) for x in LEG_X; identity rotations. The seat's
    contact point for a leg is (x, -0.05, 0) in its frame, the leg's is (0, 0.25, 0) in its frame.
    """
    seat_pts, leg_pts = box_grid(SEAT), box_grid(LEG)
    n = max(len(seat_pts), len(leg_pts))
    seat_pts = np.resize(seat_pts, (n, 3))
    leg_pts = np.resize(leg_pts, (n, 3))
    seat_pose = pose((0.0, 0.05, 0.0))
    leg_poses = [pose((x, -0.25, 0.0)) for x in LEG_X]
    if legs_first:
        s, l1, l2 = 2, 0, 1
        pts, poses, geo = [leg_pts, leg_pts, seat_pts], [*leg_poses, seat_pose], [0, 0, 1]
    else:
        s, l1, l2 = 0, 1, 2
        pts, poses, geo = [seat_pts, leg_pts, leg_pts], [seat_pose, *leg_poses], [0, 1, 1]
    contacts = []
    for leg, x in ((l1, LEG_X[0]), (l2, LEG_X[1])):
        contacts.append([s, leg, x, -0.05, 0.0])
        contacts.append([leg, s, 0.0, 0.25, 0.0])
    return shape(pts, poses, geo, [[True, True, True]] * 3, contacts, shape_id=shape_id, index=index)


def swapped_legs(sample: Sample) -> torch.Tensor:
    """GT poses of a :func:`bench` with the two legs' poses exchanged. (3, 7)."""
    pred = torch.from_numpy(sample.poses.copy())
    geo = sample.geo_ids
    a, b = [i for i in range(len(geo)) if (geo == geo[i]).sum() == 2]
    pred[[a, b]] = pred[[b, a]]
    return pred


class HandMadeScoring:
    """The helpers of this module, for tests."""

    IDENTITY_Q = IDENTITY_Q
    LEG_X = LEG_X
    pose = staticmethod(pose)
    quat_about = staticmethod(quat_about)
    cube_corners = staticmethod(cube_corners)
    box_grid = staticmethod(box_grid)
    shape = staticmethod(shape)
    batch_of = staticmethod(batch_of)
    poses_tensor = staticmethod(poses_tensor)
    bench = staticmethod(bench)
    swapped_legs = staticmethod(swapped_legs)


@pytest.fixture(scope="session")
def hm() -> type[HandMadeScoring]:
    return HandMadeScoring
