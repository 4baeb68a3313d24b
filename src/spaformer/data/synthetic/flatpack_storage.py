"""Flat-pack storage: carcasses of boards with plinths, feet cut out of the side panels, back panels
with cable holes, drawers of five boards, framed doors, L-section corner posts and shelf brackets.

Kinds (:data:`KINDS`):
- ``bookcase``: a carcass (two side panels, top, bottom, optional back) with shelves and an
  optional divider.
- ``cabinet``: a carcass with one or two doors (plain or a frame with a glass pane) and shelves.
- ``chest``: a carcass with one column of two or three drawers, each of five boards.
- ``tv_unit``: a low, wide carcass split by a divider, a back with a cable hole, a drawer of five
  boards or a door on one side, a shelf on the other.
- ``box``: an open box of four sides and a bottom, the ends with hand-hole cut-outs.
- ``corner_posts``: four L-section corner posts holding a top, a bottom, shelves and side panels.
- ``bracket_shelf``: uprights with shelves on L-shaped brackets.

The carcass stands on a front plinth board, a plinth ring, four legs, feet cut out of its side
panels, or the floor. Layout as in :mod:`.storage`: y up, centred over the origin, front along +z,
floor y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spaformer.data.synthetic import fittings, panels
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.parts import Part, PartList, distinct

KINDS = ("bookcase", "cabinet", "chest", "tv_unit", "box", "corner_posts", "bracket_shelf")
BASES = ("plinth", "plinth_ring", "legs", "feet", "none")


def storage_furniture(rng: np.random.Generator, kind: str | None = None) -> list[Part]:
    """One random flat-pack storage unit (2..20 parts); ``kind``: one of :data:`KINDS` (default: drawn)."""
    out = PartList()
    if kind is None:
        kind = str(rng.choice(KINDS, p=[0.22, 0.18, 0.16, 0.14, 0.1, 0.1, 0.1]))
    elif kind not in KINDS:
        raise ValueError(f"unknown storage furniture kind {kind!r} (choose from {', '.join(KINDS)})")
    {
        "bookcase": _bookcase,
        "cabinet": _cabinet,
        "chest": _chest,
        "tv_unit": _tv_unit,
        "box": _box,
        "corner_posts": _corner_posts,
        "bracket_shelf": _bracket_shelf,
    }[kind](out, rng)
    return out.parts


@dataclass(frozen=True)
class Inner:
    """The inside of a carcass: x0..x1, y0..y1 (between its boards), its depth d and board pt."""

    x0: float
    x1: float
    y0: float
    y1: float
    d: float
    pt: float


def _carcass(
    out: PartList,
    rng: np.random.Generator,
    w: float,
    h: float,
    d: float,
    back: bool | None = None,
    cable_hole: bool = False,
) -> Inner:
    """Side panels, top, bottom, optional back panel and the base; returns the inside."""
    pt = rng.uniform(0.015, 0.025)
    base = str(rng.choice(BASES, p=[0.3, 0.15, 0.2, 0.2, 0.15]))
    bh = rng.uniform(0.05, 0.1) if base != "none" else 0.0
    top_on = rng.random() < 0.4  # the top lies on the sides (full width) rather than between them
    side_h = h - pt if top_on else h
    side_bottom = bh if base in ("plinth_ring", "legs") else 0.0
    sh = side_h - side_bottom
    d = distinct(d, sh)
    holes = []
    if base == "feet":
        foot = rng.uniform(0.04, 0.08)
        holes.append((foot, 0, d - foot, bh))
    side = panels.board(d, sh, pt, holes, (2, 1), (0, side_bottom + sh / 2, 0))
    x = w / 2 - pt / 2
    out.copies("side_panel", side, [(x, 0, 0), (-x, 0, 0)])
    inner_w = w - 2 * pt + 0.004
    if top_on:
        out.add("top_panel", pr.box((w, pt, d), (0, h - pt / 2, 0)))
    else:
        out.add("top_panel", pr.box((inner_w, pt, d), (0, h - pt / 2, 0)))
    out.add("bottom_panel", pr.box((inner_w, pt, d), (0, bh + pt / 2, 0)))
    y0, y1 = bh + pt, h - pt
    if back if back is not None else rng.random() < 0.7:
        bt = pt * 0.4
        bhole = [(inner_w * 0.4, (y1 - y0) * 0.7, inner_w * 0.6, (y1 - y0) * 0.7 + 0.06)] if cable_hole else []
        out.add(
            "back_panel", panels.board(inner_w, y1 - y0 + 0.004, bt, bhole, (0, 1), (0, (y0 + y1) / 2, -d / 2 + bt / 2))
        )
    if base == "plinth":
        out.add("plinth", pr.box((inner_w, bh + 0.004, pt), (0, bh / 2, d / 2 - pt / 2 - rng.uniform(0.0, 0.04))))
    elif base == "plinth_ring":
        out.add("plinth", panels.ring_frame(w - 0.04, d - 0.04, bh + 0.004, pt, (0, bh / 2, -0.01)))
    elif base == "legs":
        s = rng.uniform(0.03, 0.05)
        leg = fittings.leg(str(rng.choice(fittings.LEG_STYLES)), s, bh + 0.006, (0, bh + 0.006, 0))
        lx, lz = w / 2 - s / 2 - 0.01, d / 2 - s / 2 - 0.01
        out.copies("leg", leg, [(sx * lx, 0, sz * lz) for sz in (1, -1) for sx in (-1, 1)])
    return Inner(-w / 2 + pt, w / 2 - pt, y0, y1, d, pt)


def _shelves(out: PartList, inner: Inner, x0: float, x1: float, ys: list[float]) -> None:
    """Identical shelves spanning x0..x1 at heights ys."""
    pt = inner.pt
    shelf = pr.box((x1 - x0 + 0.004, pt, distinct(inner.d - pt * 1.5, x1 - x0)), (0, 0, pt * 0.2))
    out.copies("shelf", shelf, [((x0 + x1) / 2, y, 0) for y in ys], key=f"shelf{x1 - x0:.6f}")


def _even(y0: float, y1: float, k: int) -> list[float]:
    return [y0 + (y1 - y0) * (i + 1) / (k + 1) for i in range(k)]


def _bookcase(out: PartList, rng: np.random.Generator) -> None:
    w, h = rng.uniform(0.4, 1.2), rng.uniform(0.8, 2.0)
    d = distinct(rng.uniform(0.25, 0.42), w)
    inner = _carcass(out, rng, w, h, d)
    cols = 2 if w > 0.8 and rng.random() < 0.5 else 1
    edges = [inner.x0, inner.x1]
    if cols == 2:
        div = pr.box(
            (inner.pt, inner.y1 - inner.y0 + 0.004, inner.d - inner.pt), (0, (inner.y0 + inner.y1) / 2, inner.pt / 2)
        )
        out.add("divider", div)
        edges = [inner.x0, 0.0 - inner.pt / 2, 0.0 + inner.pt / 2, inner.x1]
    k = int(rng.integers(1, 6))
    k = min(k, (20 - len(out)) // cols)
    ys = _even(inner.y0, inner.y1, k)
    for c in range(cols):
        _shelves(out, inner, edges[2 * c], edges[2 * c + 1], ys)


def _door(
    out: PartList,
    rng: np.random.Generator,
    inner: Inner,
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    right: bool,
    framed: bool,
    handle: str | None,
) -> None:
    dt = inner.pt * 0.9
    z = inner.d / 2 + dt / 2 - 0.002
    dw, dh = x1 - x0 + 0.006, y1 - y0 + 0.006
    xc, yc = (x0 + x1) / 2, (y0 + y1) / 2
    if framed:
        f = min(dw, dh) * 0.18
        out.add("door", panels.board(dw, dh, dt, [(f, f, dw - f, dh - f)], (0, 1), (xc, yc, z)), "door")
        out.add("glass", pr.box((dw - 2 * f + 0.01, dh - 2 * f + 0.01, dt * 0.3), (xc, yc, z)), "glass")
    else:
        out.add("door", pr.box((dw, dh, dt), (xc, yc, z)), "door")
    if handle is not None:
        hm = fittings.handle(handle, 0.1 if handle != "knob" else 0.035, 0.5, vertical=True)
        hx = x0 + 0.05 if right else x1 - 0.05
        out.add("door_handle", hm.moved((hx, yc, z + dt / 2)), "door_handle")


def _cabinet(out: PartList, rng: np.random.Generator) -> None:
    w, h = rng.uniform(0.4, 1.2), rng.uniform(0.6, 1.9)
    d = distinct(rng.uniform(0.3, 0.6), w)
    inner = _carcass(out, rng, w, h, d, back=True)
    n_doors = 2 if w > 0.7 else 1
    framed = rng.random() < 0.35
    handle = None if rng.random() < 0.3 else str(rng.choice(fittings.HANDLE_STYLES))
    ys = _even(inner.y0, inner.y1, int(rng.integers(0, 4)))
    _shelves(out, inner, inner.x0, inner.x1, ys)
    per = (inner.x1 - inner.x0) / n_doors
    for i in range(n_doors):
        _door(
            out,
            rng,
            inner,
            inner.x0 + per * i,
            inner.x0 + per * (i + 1),
            inner.y0,
            inner.y1,
            i % 2 == 1,
            framed,
            handle,
        )


def _drawer_column(
    out: PartList,
    rng: np.random.Generator,
    inner: Inner,
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    rows: int,
    handles: bool,
) -> None:
    """``rows`` identical five-board drawers filling x0..x1, y0..y1 (fronts flush with the carcass)."""
    dh = (y1 - y0) / rows
    dw = x1 - x0
    dt = inner.pt
    z = inner.d / 2 + dt / 2 - 0.002
    grip = not handles
    hstyle = str(rng.choice(["bar", "knob", "slab"]))
    for r in range(rows):
        yc = y1 - dh * (r + 0.5)
        for label, mesh, key in panels.drawer(dw + 0.004, dh - 0.004, inner.d * 0.85, dt, ((x0 + x1) / 2, yc, z), grip):
            out.add(label, mesh, key)
        if handles:
            hm = fittings.handle(hstyle, min(0.12, dw * 0.4) if hstyle != "knob" else 0.035, 0.5)
            out.add("handle", hm.moved(((x0 + x1) / 2, yc, z + dt / 2)), "handle")


def _chest(out: PartList, rng: np.random.Generator) -> None:
    w, h = rng.uniform(0.4, 1.0), rng.uniform(0.45, 1.1)
    d = distinct(rng.uniform(0.35, 0.5), w)
    inner = _carcass(out, rng, w, h, d, back=rng.random() < 0.5)
    budget = 20 - len(out)
    handles = rng.random() < 0.6
    per = 6 if handles else 5
    most = max(1, min(3, budget // per))
    options = [
        r for r in range(1, most + 1) if max(w, (inner.y1 - inner.y0) / r) >= 1.5 * min(w, (inner.y1 - inner.y0) / r)
    ]
    rows = int(rng.choice(options)) if options else 1
    _drawer_column(out, rng, inner, inner.x0, inner.x1, inner.y0, inner.y1, rows, handles)


def _tv_unit(out: PartList, rng: np.random.Generator) -> None:
    w, h = rng.uniform(1.0, 1.8), rng.uniform(0.35, 0.6)
    d = rng.uniform(0.35, 0.5)
    inner = _carcass(out, rng, w, h, d, back=True, cable_hole=True)
    split = inner.x0 + (inner.x1 - inner.x0) * rng.uniform(0.4, 0.6)
    pt = inner.pt
    out.add(
        "divider", pr.box((pt, inner.y1 - inner.y0 + 0.004, inner.d - pt), (split, (inner.y0 + inner.y1) / 2, pt / 2))
    )
    left, right = (inner.x0, split - pt / 2), (split + pt / 2, inner.x1)
    if rng.random() < 0.5:
        _shelves(out, inner, *left, [(inner.y0 + inner.y1) / 2])
    if rng.random() < 0.6:
        _drawer_column(out, rng, inner, *right, inner.y0, inner.y1, 1, rng.random() < 0.5)
    else:
        _door(out, rng, inner, *right, inner.y0, inner.y1, True, False, None if rng.random() < 0.5 else "bar")


def _box(out: PartList, rng: np.random.Generator) -> None:
    w = rng.uniform(0.3, 0.8)
    h = distinct(rng.uniform(0.2, 0.5), w - 0.04)
    d = distinct(rng.uniform(0.25, 0.6), w, h)
    t = rng.uniform(0.012, 0.022)
    slot = rng.random() < 0.7
    sw = min(0.12, d * 0.35)
    holes = [((d - sw) / 2, h * 0.72, (d + sw) / 2, h * 0.72 + 0.03)] if slot else []
    end = panels.board(d, h, t, holes, (2, 1), (0, h / 2, 0))
    x = w / 2 - t / 2
    out.copies("side_panel", end, [(x, 0, 0), (-x, 0, 0)])
    long = pr.box((w - 2 * t + 0.004, h, t), (0, h / 2, 0))
    z = d / 2 - t / 2
    out.copies("front_panel", long, [(0, 0, z), (0, 0, -z)])
    out.add("bottom_panel", pr.box((w - 2 * t + 0.004, t, d - 2 * t + 0.004), (0, t / 2 + 0.004, 0)))
    if rng.random() < 0.3:
        out.add("lid", pr.box((w + 0.01, t, d + 0.01), (0, h + t / 2, 0)))


def _corner_posts(out: PartList, rng: np.random.Generator) -> None:
    w, h = rng.uniform(0.4, 0.9), rng.uniform(0.6, 1.8)
    d = distinct(rng.uniform(0.3, 0.6), w)
    arm = rng.uniform(0.04, 0.1)
    t = rng.uniform(0.012, 0.02)
    for sx in (-1, 1):
        for sz in (-1, 1):  # the L opens inwards: its arms point to the centre
            post = panels.l_profile(arm, arm * 1.2, t, h, (0, 2), (sx * w / 2, h / 2, sz * d / 2), (-sx, -sz))
            out.add("post", post, "post")
    pt = rng.uniform(0.015, 0.025)
    board = pr.box((w - 2 * t + 0.004, pt, d - 2 * t + 0.004), (0, 0, 0))
    k = int(rng.integers(0, 4))
    ys = [h - pt / 2, pt / 2 + rng.uniform(0.0, 0.12)]
    ys += _even(ys[1], ys[0], k)
    out.add("top_panel", board.moved((0, ys[0], 0)))
    out.add("bottom_panel", board.moved((0, ys[1], 0)))
    out.copies("shelf", board, [(0, y, 0) for y in ys[2:]], key="shelf")
    if rng.random() < 0.6:
        side = pr.box((t * 0.6, h * 0.9, d - 2 * arm * 1.2 + 0.01), (0, h / 2, 0))
        out.copies("side_panel", side, [(w / 2 - t / 2, 0, 0), (-w / 2 + t / 2, 0, 0)])
    if rng.random() < 0.5:
        out.add("back_panel", pr.box((w - 2 * arm + 0.01, h * 0.9, t * 0.6), (0, h / 2, -d / 2 + t / 2)))


def _bracket_shelf(out: PartList, rng: np.random.Generator) -> None:
    n_up = int(rng.choice([1, 2], p=[0.35, 0.65]))
    h = rng.uniform(0.8, 2.0)
    uw, ut = rng.uniform(0.03, 0.05), rng.uniform(0.015, 0.025)
    w = rng.uniform(0.3, 0.5) if n_up == 1 else rng.uniform(0.6, 1.2)
    d = distinct(rng.uniform(0.18, 0.35), w)
    ux = [0.0] if n_up == 1 else [-w / 2 + rng.uniform(0.08, 0.15), w / 2 - rng.uniform(0.08, 0.15)]
    ux = [ux[0]] if n_up == 1 else [ux[0], -ux[0]]
    up = pr.box((uw, h, ut), (0, h / 2, -d / 2 - ut / 2))
    out.copies("upright", up, [(x, 0, 0) for x in ux])
    k = int(rng.integers(2, 6 if n_up == 1 else 5))
    st = rng.uniform(0.015, 0.025)
    shelf = pr.box((w, st, d), (0, 0, 0))
    ys = [h * (0.15 + 0.8 * i / max(k - 1, 1)) for i in range(k)]
    arm = d * rng.uniform(0.5, 0.8)
    bt = rng.uniform(0.004, 0.008)
    bw = uw * 0.8
    bracket = panels.l_profile(arm, arm * rng.uniform(0.45, 0.7), bt, bw, (2, 1), (0, 0, -d / 2), (1, -1))
    for y in ys:
        out.add("shelf", shelf.moved((0, y, 0)), "shelf")
        for x in ux:
            out.add("bracket", bracket.moved((x, y - st / 2, 0)), "bracket")
