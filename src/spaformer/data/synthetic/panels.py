"""Flat-pack part shapes: boards with cut-outs, frames that include their legs, L and U profiles,
trays (a top with its apron) and drawers made of five boards.

The fused parts real flat-pack furniture comes in (a chair's back frame with its rear legs, a
table's end frame with two legs and an apron, a side panel whose cut-out leaves two feet) are all
boards with rectangular holes, built by :func:`board` on
:func:`~spaformer.data.synthetic.primitives.grid_extrusion`, so each is one closed surface
without inner walls. Pure functions (sizes, placement) -> Mesh; y up, front along +z.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.parts import distinct

Rect = tuple[float, float, float, float]  # (u0, v0, u1, v1) in a board's own coordinates


def board(
    size_u: float,
    size_v: float,
    thickness: float,
    holes: Sequence[Rect] = (),
    axes: tuple[int, int] = (0, 1),
    center: pr.Vec3 = (0.0, 0.0, 0.0),
) -> pr.Mesh:
    """A board of ``size_u`` x ``size_v`` x ``thickness`` with rectangular cut-outs, centred at ``center``.

    holes: rectangles ``(u0, v0, u1, v1)`` measured from the board's lower-left corner (u in
    [0, size_u], v in [0, size_v]), clipped to the board; a hole reaching an edge is a notch (the gap
    between two legs, a handle slot). ``axes``: the world axes of u and v (``(0, 1)``: a board
    facing +z; ``(2, 1)``: a side panel facing x; ``(0, 2)``: a horizontal board); the thickness
    runs along the third axis.
    """
    clipped = [
        (max(0.0, a), max(0.0, b), min(size_u, c), min(size_v, d))
        for a, b, c, d in holes
        if min(size_u, c) > max(0.0, a) and min(size_v, d) > max(0.0, b)
    ]
    us = np.unique(np.r_[0.0, size_u, [h[0] for h in clipped], [h[2] for h in clipped]])
    vs = np.unique(np.r_[0.0, size_v, [h[1] for h in clipped], [h[3] for h in clipped]])
    cu, cv = (us[:-1] + us[1:]) / 2, (vs[:-1] + vs[1:]) / 2
    filled = np.ones((len(cu), len(cv)), dtype=bool)
    for a, b, c, d in clipped:
        filled &= ~(((cu > a) & (cu < c))[:, None] & ((cv > b) & (cv < d))[None, :])
    return pr.grid_extrusion(us - size_u / 2, vs - size_v / 2, filled, thickness, axes, center)


def legged_frame(
    width: float,
    height: float,
    leg: float,
    rails: Sequence[tuple[float, float]],
    thickness: float,
    axes: tuple[int, int] = (0, 1),
    center: pr.Vec3 = (0.0, 0.0, 0.0),
) -> pr.Mesh:
    """Two legs of width ``leg`` at the ends of a ``width`` x ``height`` board, joined by ``rails``.

    rails: ``(v0, v1)`` bands measured from the bottom edge that span between the legs; what lies
    between the legs outside every rail is cut out. One rail at the top is a U-frame (front legs
    and the seat rail, a table's end frame), a rail at the top and one lower down an H or a ladder,
    a single band from a low cut to the top a side panel standing on two feet.
    """
    holes = frame_holes(width, height, leg, rails)
    return board(width, height, thickness, holes, axes, center)


def frame_holes(width: float, height: float, leg: float, rails: Sequence[tuple[float, float]]) -> list[Rect]:
    """The cut-outs of :func:`legged_frame`: what lies between the two legs outside every rail."""
    bands = sorted((max(0.0, a), min(height, b)) for a, b in rails)
    holes, v = [], 0.0
    for a, b in bands:
        if a > v:
            holes.append((leg, v, width - leg, a))
        v = max(v, b)
    if v < height:
        holes.append((leg, v, width - leg, height))
    return holes


def l_profile(
    arm_u: float,
    arm_v: float,
    thickness: float,
    length: float,
    axes: tuple[int, int] = (0, 2),
    corner: pr.Vec3 = (0.0, 0.0, 0.0),
    signs: tuple[int, int] = (1, 1),
) -> pr.Mesh:
    """A bar of L section (arms ``arm_u`` and ``arm_v``, both ``thickness`` thick) of ``length``.

    The section lies in the plane of the world ``axes``, its outer corner at ``corner``, its arms
    pointing along ``signs`` (+1 / -1) of those axes; the bar is centred on ``corner`` along the
    third axis. A corner post (axes (0, 2), extruded along y), a shelf bracket, a seat and back
    bent from one sheet (axes (2, 1), extruded along x).
    """
    t = thickness
    m = pr.grid_extrusion([0.0, t, arm_u], [0.0, t, arm_v], np.array([[True, True], [True, False]]), length, axes)
    for axis, s in zip(axes, signs, strict=True):
        if s < 0:
            m = m.mirrored(axis)
    return m.moved(corner)


def u_profile(
    width: float,
    height: float,
    thickness: float,
    length: float,
    axes: tuple[int, int] = (0, 1),
    center: pr.Vec3 = (0.0, 0.0, 0.0),
) -> pr.Mesh:
    """A channel of U section: a base ``width`` wide and two arms ``height`` tall, all ``thickness``
    thick, extruded by ``length``. ``center`` is the middle of the base's outer face (u centred, v
    from there up the arms). A plinth open at the back (axes (0, 2), extruded along y), a bench
    folded from one board (an upside-down U: mirror it)."""
    t = thickness
    filled = np.array([[True, True], [True, False], [True, True]])
    m = pr.grid_extrusion(
        [-width / 2, -width / 2 + t, width / 2 - t, width / 2], [0.0, t, height], filled, length, axes
    )
    return m.moved(center)


def ring_frame(
    width: float, depth: float, height: float, thickness: float, center: pr.Vec3 = (0.0, 0.0, 0.0)
) -> pr.Mesh:
    """Four boards of ``height`` around a ``width`` x ``depth`` rectangle (plan view), as one part:
    a plinth or an apron ring, centred at ``center``."""
    t = thickness
    holes = [(t, t, width - t, depth - t)]
    return board(width, depth, height, holes, (0, 2), center)


def tray(
    width: float,
    depth: float,
    top_thickness: float,
    apron_height: float,
    apron_thickness: float,
    inset: float,
    top_center: pr.Vec3,
) -> pr.Mesh:
    """A top with its apron as one part: the ``width`` x ``depth`` top centred at ``top_center``,
    and under it a ring of boards ``apron_height`` tall set ``inset`` in from the edges (a table
    top with apron, a seat with its apron, a bench seat)."""
    x, y, z = (float(c) for c in top_center)
    top = pr.box((width, top_thickness, depth), (x, y, z))
    ring = ring_frame(
        width - 2 * inset,
        depth - 2 * inset,
        apron_height,
        apron_thickness,
        (x, y - top_thickness / 2 - apron_height / 2 + 0.002, z),
    )
    return pr.merge([top, ring])


def drawer(
    width: float,
    height: float,
    depth: float,
    thickness: float,
    front_center: pr.Vec3,
    grip: bool = False,
    key: str = "drawer",
) -> list[tuple[str, pr.Mesh, str]]:
    """A drawer as five boards: front, two sides, back and bottom, as (label, mesh, key) triples.

    The front (``width`` x ``height`` x ``thickness``) is centred at ``front_center``; the box
    behind it is a little narrower and lower (its sides run ``depth`` back, kept apart from the
    height so that their frame is well defined). ``grip``: a hand-hole slot near the top of the
    front instead of a handle. Keys are shared by equal boards, so the drawers of one unit made
    with the same sizes share their groups.
    """
    x, y, z = (float(c) for c in front_center)
    t = thickness
    bw = width - 4 * t
    bh = height * 0.8
    dd = _apart(depth, (bh, bw - 2 * t))
    y0 = y - height / 2 + t  # the box's bottom edge
    zb = z - t / 2  # the front's back face
    holes = []
    if grip:
        gw, gh = min(0.12, width * 0.35), min(0.03, height * 0.2)
        holes = [((width - gw) / 2, height - 2.2 * gh, (width + gw) / 2, height - 1.2 * gh)]
    front = board(width, height, t, holes, (0, 1), (x, y, z))
    side = pr.box((t, bh, dd), (0.0, y0 + bh / 2, zb - dd / 2 + 0.002))
    back = pr.box((bw - 2 * t + 0.004, bh, t), (x, y0 + bh / 2, zb - dd + t / 2 + 0.002))
    bottom = pr.box((bw - 2 * t + 0.004, t, dd - t), (x, y0 + t / 2, zb - (dd - t) / 2 + 0.002))
    sx = bw / 2 - t / 2
    return [
        ("drawer_front", front, f"{key}_front"),
        ("drawer_side", side.moved((x - sx, 0, 0)), f"{key}_side"),
        ("drawer_side", side.moved((x + sx, 0, 0)), f"{key}_side"),
        ("drawer_back", back, f"{key}_back"),
        ("drawer_bottom", bottom, f"{key}_bottom"),
    ]


def _apart(value: float, others: Sequence[float], ratio: float = 1.4) -> float:
    """The largest of 40 steps from ``value`` down to 0.3 ``value`` that is at least ``ratio`` away
    from each of ``others`` (so a board of these sizes has a well-defined frame); the
    :func:`~spaformer.data.synthetic.parts.distinct` shrink when none is."""
    for v in np.linspace(value, 0.3 * value, 40):
        if all(max(v, o) >= ratio * min(v, o) for o in others):
            return float(v)
    return distinct(value, *others, ratio=ratio)
