"""Flat-pack tables and desks: the fused decompositions of knock-down furniture.

Kinds (:data:`KINDS`):
- ``apron_top``: a top with its apron as one part, four legs, optional lower shelf or stretchers.
- ``end_frames``: a top, two end frames (two legs, an apron and optionally a low stretcher in one
  board), one or two long rails between them, an optional lower shelf.
- ``panel_sides``: a top on four boards with cut-outs: U-frames (two legs and an apron each) or
  L-shaped boards (one leg and one apron each, set round the top like a pinwheel).
- ``side_panels``: a desk, console or side table: a top, two side panels (plain or with a cut-out
  between two feet), shelves, a back or modesty panel, drawers of five boards hanging under the top.
- ``pedestal``: a top, a column, a cross bracket under the top and two crossed feet boards
  slotted into each other (or a base plate).

Layout as in :mod:`.tables`: y up, the top centred over the origin, long side along x, front along
+z, floor y = 0.
"""

from __future__ import annotations

import numpy as np

from spaformer.data.synthetic import fittings, panels
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.parts import Part, PartList, distinct

KINDS = ("apron_top", "end_frames", "panel_sides", "side_panels", "pedestal")


def table(rng: np.random.Generator, kind: str | None = None) -> list[Part]:
    """One random flat-pack table or desk (2..20 parts); ``kind``: one of :data:`KINDS` (default: drawn)."""
    out = PartList()
    if kind is None:
        kind = str(rng.choice(KINDS, p=[0.24, 0.2, 0.16, 0.28, 0.12]))
    elif kind not in KINDS:
        raise ValueError(f"unknown table kind {kind!r} (choose from {', '.join(KINDS)})")
    low = rng.random() < 0.3
    h = rng.uniform(0.4, 0.5) if low else rng.uniform(0.7, 0.77)
    length = rng.uniform(0.6, 1.6)
    depth = distinct(rng.uniform(0.45, 0.8) * min(length, 1.0), length)
    t = rng.uniform(0.02, 0.05)
    {
        "apron_top": _apron_top,
        "end_frames": _end_frames,
        "panel_sides": _panel_sides,
        "side_panels": _side_panels,
        "pedestal": _pedestal,
    }[kind](out, rng, length, depth, h, t)
    return out.parts


def _apron_top(out: PartList, rng: np.random.Generator, length: float, depth: float, h: float, t: float) -> None:
    tray_on_legs(
        out,
        rng,
        "top",
        length,
        depth,
        h,
        t,
        (0.05, 0.12),
        (0.0, 0.05),
        (0.04, 0.07),
        (0.45, 0.35, 0.2),
        (0.12, 0.3),
        h - t,
        0.018,
    )


def tray_on_legs(
    out: PartList,
    rng: np.random.Generator,
    label: str,
    width: float,
    depth: float,
    h: float,
    t: float,
    apron: tuple[float, float],
    inset: tuple[float, float],
    leg: tuple[float, float],
    extras: tuple[float, float, float],
    shelf_y: tuple[float, float],
    shelf_scale: float,
    shelf_t: float,
) -> tuple[str, float, float, float]:
    """A top (or a seat, ``label``) with its apron as one part on four legs set inside the apron
    ring, and no extra, a lower shelf or two side stretchers (probabilities ``extras``).

    apron, inset, leg: ranges of the apron height, its inset from the edges and the leg width;
    the shelf or stretchers at ``shelf_scale * uniform(*shelf_y)`` above the floor. Returns the
    extra ("none", "shelf", "stretchers"), the legs' x offset and width, and the extra's height.
    """
    ah = rng.uniform(*apron)
    at = rng.uniform(0.015, 0.025)
    ins = rng.uniform(*inset)
    out.add(label, panels.tray(width, depth, t, ah, at, ins, (0, h - t / 2, 0)))
    s = rng.uniform(*leg)
    under = h - t
    lx, lz = width / 2 - ins - at - s / 2, depth / 2 - ins - at - s / 2
    mesh = fittings.leg(str(rng.choice(fittings.LEG_STYLES)), s, under + 0.004, (0, under + 0.004, 0))
    out.copies("leg", mesh, [(sx * lx, 0, sz * lz) for sz in (1, -1) for sx in (-1, 1)])
    extra = str(rng.choice(["none", "shelf", "stretchers"], p=list(extras)))
    ys = rng.uniform(*shelf_y) * shelf_scale
    if extra == "shelf":
        out.add("shelf", pr.box((2 * lx + s * 0.6, shelf_t, 2 * lz + s * 0.6), (0, ys, 0)))
    elif extra == "stretchers":
        bar = pr.box((s * 0.4, s * 0.6, 2 * lz), (0, ys, 0))
        out.copies("side_stretcher", bar, [(lx, 0, 0), (-lx, 0, 0)])
    return extra, lx, s, ys


def _end_frames(out: PartList, rng: np.random.Generator, length: float, depth: float, h: float, t: float) -> None:
    out.add("top", pr.box((length, t, depth), (0, h - t / 2, 0)))
    under = h - t
    ft = rng.uniform(0.03, 0.05)  # frame thickness (x)
    lw = rng.uniform(0.04, 0.07)
    ah = rng.uniform(0.06, 0.12)
    fd = distinct(depth * rng.uniform(0.8, 0.95), under)
    rails = [(under - ah, under + 0.004)]
    if rng.random() < 0.5:
        ys = rng.uniform(0.1, 0.25) * under
        rails.append((ys, ys + ah * 0.6))
    frame = panels.legged_frame(fd, under + 0.004, lw, rails, ft, (2, 1), (0, (under + 0.004) / 2, 0))
    x = length / 2 - ft / 2 - rng.uniform(0.02, 0.12)
    out.copies("end_frame", frame, [(x, 0, 0), (-x, 0, 0)])
    span = 2 * x - ft + 0.008
    rt = rng.uniform(0.018, 0.03)
    if rng.random() < 0.6:
        rail = pr.box((span, ah, rt), (0, under - ah / 2, 0))
        z = fd / 2 - lw / 2
        out.copies("apron", rail, [(0, 0, z), (0, 0, -z)])
    else:
        out.add("apron", pr.box((span, ah, rt), (0, under - ah / 2, -fd / 2 + lw / 2)))
    if rng.random() < 0.4:
        ys = rng.uniform(0.1, 0.2) * under
        out.add("shelf", pr.box((span, 0.018, fd - lw), (0, ys, 0)))


def _panel_sides(out: PartList, rng: np.random.Generator, length: float, depth: float, h: float, t: float) -> None:
    out.add("top", pr.box((length, t, depth), (0, h - t / 2, 0)))
    under = h - t + 0.004
    bt = rng.uniform(0.015, 0.025)
    lw = rng.uniform(0.05, 0.1)
    ah = rng.uniform(0.06, 0.14)
    inset = rng.uniform(0.0, 0.04)
    fl = distinct(length - 2 * inset, under)
    fd = distinct(depth - 2 * inset, under, fl)
    zf, xs = fd / 2 - bt / 2, fl / 2 - bt / 2
    if rng.random() < 0.55:  # four U-frames: front and back, two sides (butted between them)
        front = panels.legged_frame(fl, under, lw, [(under - ah, under)], bt, (0, 1), (0, under / 2, 0))
        side = panels.legged_frame(fd - 2 * bt + 0.006, under, lw, [(under - ah, under)], bt, (2, 1), (0, under / 2, 0))
        out.copies("leg_frame", front, [(0, 0, zf), (0, 0, -zf)], key="frame_long")
        out.copies("side_leg_frame", side, [(xs, 0, 0), (-xs, 0, 0)], key="frame_short")
        return
    # Four L-boards (a leg at one end, an apron along the rest), pinwheel round the top.
    long = panels.board(fl - bt, under, bt, [(lw, 0, fl - bt, under - ah)], (0, 1), (0, under / 2, 0))
    short = panels.board(fd - bt, under, bt, [(lw, 0, fd - bt, under - ah)], (2, 1), (0, under / 2, 0))
    half = pr.rotation("y", np.pi)
    out.add("leg_frame", long.moved((-bt / 2, 0, zf)), "l_long")
    out.add("leg_frame", long.rotated(half).moved((bt / 2, 0, -zf)), "l_long")
    out.add("side_leg_frame", short.rotated(half).moved((xs, 0, bt / 2)), "l_short")
    out.add("side_leg_frame", short.moved((-xs, 0, -bt / 2)), "l_short")


def _side_panels(out: PartList, rng: np.random.Generator, length: float, depth: float, h: float, t: float) -> None:
    out.add("top", pr.box((length, t, depth), (0, h - t / 2, 0)))
    under = h - t + 0.004
    pt = rng.uniform(0.016, 0.03)
    sd = distinct(depth * rng.uniform(0.9, 1.0), under)
    holes = []
    if rng.random() < 0.6:  # a cut-out between two feet
        foot = rng.uniform(0.05, 0.1)
        cut = rng.uniform(0.04, 0.15)
        holes.append((foot, 0, sd - foot, cut))
    if rng.random() < 0.25:  # a handle or cable slot near the top
        holes.append((sd * 0.35, under - 0.08, sd * 0.65, under - 0.05))
    side = panels.board(sd, under, pt, holes, (2, 1), (0, under / 2, 0))
    x = length / 2 - pt / 2 - rng.uniform(0.0, 0.05)
    out.copies("side_panel", side, [(x, 0, 0), (-x, 0, 0)])
    inner = 2 * x - pt + 0.006
    if rng.random() < 0.6:
        mh = under * rng.uniform(0.2, 0.6)
        out.add("back_panel", pr.box((inner, mh, pt * 0.6), (0, under - mh / 2, -sd / 2 + 0.03)))
    n_shelves = int(rng.choice([0, 1, 2], p=[0.4, 0.4, 0.2]))
    shelf = pr.box((inner, pt, distinct(sd - 0.02, inner)), (0, 0, 0))
    ys = [under * (0.15 + 0.3 * i) for i in range(n_shelves)]
    out.copies("shelf", shelf, [(0, y, 0) for y in ys])
    if under > 0.55 and rng.random() < 0.55:
        n = int(rng.integers(1, 3)) if inner > 0.8 else 1
        dw = min(rng.uniform(0.35, 0.55), inner / n)
        dh = rng.uniform(0.1, 0.16)
        dt = rng.uniform(0.012, 0.018)
        grip = rng.random() < 0.4
        z = sd / 2 - dt / 2
        x0s = [x - pt / 2 - dw / 2 - 0.002, -(x - pt / 2 - dw / 2 - 0.002)][:n]
        for xc in x0s:
            for label, mesh, key in panels.drawer(dw, dh, sd * 0.8, dt, (xc, under - dh / 2 - 0.004, z), grip):
                out.add(label, mesh, key)
            if not grip:
                hmesh = fittings.handle("bar", min(0.12, dw * 0.4)).moved((xc, under - dh / 2 - 0.004, z + dt / 2))
                out.add("handle", hmesh, "handle")


def _pedestal(out: PartList, rng: np.random.Generator, length: float, depth: float, h: float, t: float) -> None:
    r = rng.uniform(0.3, 0.5)
    if rng.random() < 0.6:
        out.add("top", pr.disc(r, t, (0, h - t / 2, 0), sections=40))
    else:
        out.add("top", pr.box((2 * r, t, distinct(2 * r * 0.9, 2 * r)), (0, h - t / 2, 0)))
    under = h - t
    cr = rng.uniform(0.03, 0.07)
    bt = rng.uniform(0.018, 0.03)
    fh = rng.uniform(0.04, 0.08)
    plate_t = rng.uniform(0.018, 0.03)
    col_bottom, col_top = fh * 0.5, under - plate_t * 0.5
    if rng.random() < 0.5:
        col = pr.cylinder(cr, col_top - col_bottom, (0, (col_top + col_bottom) / 2, 0), sections=20)
    else:
        col = pr.box((2 * cr, col_top - col_bottom, 1.5 * cr), (0, (col_top + col_bottom) / 2, 0))
    out.add("column", col)
    reach = r * rng.uniform(0.4, 0.7)
    arm = max(2 * cr, 0.06) * rng.uniform(1.0, 1.5)
    lo, hi = reach - arm / 2, reach + arm / 2
    corners = [(0, 0, lo, lo), (hi, 0, 2 * reach, lo), (0, hi, lo, 2 * reach), (hi, hi, 2 * reach, 2 * reach)]
    bracket = panels.board(2 * reach, 2 * reach, plate_t, corners, (0, 2), (0, under - plate_t / 2 + 0.002, 0))
    out.add("support_plate", bracket)  # a cross of two arms under the top
    foot_len = r * rng.uniform(1.2, 1.7)
    if rng.random() < 0.65:  # two feet boards, slotted into each other
        a = panels.board(
            foot_len, fh, bt, [(foot_len / 2 - bt / 2, fh / 2, foot_len / 2 + bt / 2, fh)], (0, 1), (0, fh / 2, 0)
        )
        b = panels.board(
            foot_len * 0.9,
            fh,
            bt,
            [(foot_len * 0.45 - bt / 2, 0, foot_len * 0.45 + bt / 2, fh / 2)],
            (2, 1),
            (0, fh / 2, 0),
        )
        out.add("foot", a)
        out.add("foot", b)
    else:
        out.add("base", pr.box((foot_len, fh * 0.6, distinct(foot_len * 0.9, foot_len)), (0, fh * 0.3, 0)))
