"""Flat-pack chairs, stools and benches: the fused decompositions of knock-down furniture.

Kinds (:data:`KINDS`):
- ``frames``: a back frame that includes the rear legs (a lean-back optional), a U-frame with the
  front legs and the front seat rail, two side rails, a seat board, optional low side stretchers.
- ``side_frames``: two side frames (front leg, rear leg and rails in one board; tall ones go on
  up as the back posts), a seat, back rails or a back board, optional stretchers.
- ``rear_posts``: rear legs and back posts as one piece each, separate front legs, a seat, its
  apron (front and side rails), a back of a top rail with slats or a board, optional stretchers.
- ``apron_seat``: a stool or a bench: a seat with its apron as one part, four legs, optional lower
  shelf or stretchers.
- ``shell``: seat and back bent from one sheet (an L), on two closed sled frames or four legs.
- ``slotted``: two crossed boards, slotted into each other, standing on feet cut out of them, and
  a seat.

Layout as in :mod:`.seating`: y up, the seat centred over the origin, front along +z, floor y = 0.
Joints overlap (a few millimetres) so that the parts touch.
"""

from __future__ import annotations

import numpy as np

from spaformer.data.synthetic import fittings, flatpack_tables, panels
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.parts import Part, PartList, distinct

KINDS = ("frames", "side_frames", "rear_posts", "apron_seat", "shell", "slotted")


def chair(rng: np.random.Generator, kind: str | None = None) -> list[Part]:
    """One random flat-pack chair, stool or bench (2..20 parts); ``kind``: one of :data:`KINDS` (default: drawn)."""
    out = PartList()
    if kind is None:
        kind = str(rng.choice(KINDS, p=[0.24, 0.18, 0.2, 0.16, 0.12, 0.1]))
    elif kind not in KINDS:
        raise ValueError(f"unknown chair kind {kind!r} (choose from {', '.join(KINDS)})")
    w, d = rng.uniform(0.42, 0.54), rng.uniform(0.4, 0.5)
    h = rng.uniform(0.42, 0.48)
    ts = rng.uniform(0.015, 0.035)
    {
        "frames": _frames,
        "side_frames": _side_frames,
        "rear_posts": _rear_posts,
        "apron_seat": _apron_seat,
        "shell": _shell,
        "slotted": _slotted,
    }[kind](out, rng, w, d, h, ts)
    return out.parts


def _back_rails(rng: np.random.Generator, y0: float, y1: float) -> list[tuple[float, float]]:
    """Rails of a back between heights y0 and y1: a solid back, a top rail, or a top and a mid rail."""
    style = str(rng.choice(["solid", "top", "top_mid"], p=[0.35, 0.35, 0.3]))
    if style == "solid":
        return [(y0 - 0.01, y1)]
    top = rng.uniform(0.06, 0.14)
    rails = [(y1 - top, y1)]
    if style == "top_mid":
        mid = (y0 + y1 - top) / 2
        rails.append((mid - top * 0.3, mid + top * 0.3))
    return rails


def _frames(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    lw = rng.uniform(0.035, 0.05)  # leg width (x)
    lt = rng.uniform(0.025, 0.045)  # frame thickness (z)
    rail_h = rng.uniform(0.05, 0.09)
    under = h - ts
    bh = rng.uniform(0.35, 0.5)
    tilt = rng.uniform(0.0, 0.22) if rng.random() < 0.6 else 0.0
    zb, zf = -d / 2 + lt / 2, d / 2 - lt / 2
    lower = panels.legged_frame(w, under, lw, [(under - rail_h, under)], lt, (0, 1), (0, under / 2, zb))
    upper = panels.legged_frame(
        w, bh + ts, lw, _back_rails(rng, ts + 0.03, bh + ts), lt, (0, 1), (0, under + (bh + ts) / 2, zb)
    )
    upper = upper.rotated(pr.rotation("x", -tilt), (0, under, zb))
    out.add("back_frame", pr.merge([lower, upper.moved((0, -0.004, 0))]))
    front = panels.legged_frame(w, under, lw, [(under - rail_h, under)], lt, (0, 1), (0, under / 2, zf))
    out.add("front_frame", front)
    rt = rng.uniform(0.018, 0.03)
    rail = pr.box((rt, rail_h, d - 2 * lt + 0.008), (0, under - rail_h / 2, 0))
    out.copies("side_rail", rail, [(w / 2 - rt / 2 - 0.004, 0, 0), (-w / 2 + rt / 2 + 0.004, 0, 0)])
    out.add("seat", pr.box((w - 0.01, ts, d - 0.01), (0, h - ts / 2 - 0.001, 0)))
    if rng.random() < 0.4:
        ys = rng.uniform(0.1, 0.2)
        bar = pr.box((rt, rt * 1.4, d - 2 * lt + 0.008), (0, ys, 0))
        x = w / 2 - lw / 2
        out.copies("side_stretcher", bar, [(x, 0, 0), (-x, 0, 0)])


def _side_frames(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    st = rng.uniform(0.02, 0.032)  # board thickness (x)
    lw = rng.uniform(0.04, 0.06)  # leg width (z)
    rail_h = rng.uniform(0.05, 0.1)
    under = h - ts
    tall = rng.random() < 0.6
    bh = rng.uniform(0.35, 0.5)
    height = h + bh if tall else under
    rails = [(under - rail_h, under)]
    if rng.random() < 0.5:
        ys = rng.uniform(0.08, 0.18)
        rails.append((ys, ys + rail_h * 0.6))
    d = distinct(d, height)
    holes = panels.frame_holes(d, under, lw, rails)
    if tall:  # above the seat only the rear post goes on: u = 0 is the back (z = -d/2)
        holes.append((lw, under, d, height))
    side = panels.board(d, height, st, holes, (2, 1), (0, height / 2, 0))
    x = w / 2 - st / 2
    out.copies("side_frame", side, [(x, 0, 0), (-x, 0, 0)])
    inner = w - 2 * st + 0.008
    out.add("seat", pr.box((inner, ts, d - 0.01), (0, h - ts / 2, 0)))
    zb = -d / 2 + lw / 2
    if tall:
        k = int(rng.integers(1, 4))
        rh = rng.uniform(0.04, 0.1)
        rail = pr.box((inner, rh, lw * 0.6), (0, 0, zb))
        top = h + bh - rh / 2
        ys = [top - (top - h - 0.08) * i / max(k - 1, 1) * 0.9 for i in range(k)]
        out.copies("back_rail", rail, [(0, y, 0) for y in ys])
    else:
        bt = rng.uniform(0.015, 0.025)
        out.add("back", pr.box((w, bh + rail_h, bt), (0, under - rail_h + (bh + rail_h) / 2, -d / 2 - bt / 2 + 0.003)))
    if rng.random() < 0.4:
        ys = rng.uniform(0.08, 0.2)
        out.add("stretcher", pr.box((inner, 0.03, 0.02), (0, ys, d / 2 - lw / 2)))


def _rear_posts(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    pw = rng.uniform(0.03, 0.045)
    pd = pw * rng.uniform(0.7, 0.8)
    under = h - ts
    bh = rng.uniform(0.35, 0.55)
    tilt = rng.uniform(0.0, 0.2)
    zb = -d / 2 + pd / 2
    x = w / 2 - pw / 2
    pivot = (0, under, zb)
    lower = pr.box((pw, under + 0.01, pd), (0, (under + 0.01) / 2, zb))
    upper = pr.box((pw, bh + ts, pd), (0, under + (bh + ts) / 2, zb)).rotated(pr.rotation("x", -tilt), pivot)
    post = pr.merge([lower, upper])
    out.copies("back_leg", post, [(x, 0, 0), (-x, 0, 0)])
    leg = fittings.leg(str(rng.choice(["square", "round"])), pw, under, (0, under, d / 2 - pd / 2))
    out.copies("leg", leg, [(x, 0, 0), (-x, 0, 0)])
    out.add("seat", pr.box((w, ts, d), (0, h - ts / 2, 0)))
    ah, at = rng.uniform(0.05, 0.08), rng.uniform(0.015, 0.022)
    out.add("apron", pr.box((w - 2 * pw + 0.008, ah, at), (0, under - ah / 2, d / 2 - pd / 2)))
    side = pr.box((at, ah, d - 2 * pd + 0.008), (0, under - ah / 2, 0))
    out.copies("side_apron", side, [(x, 0, 0), (-x, 0, 0)])
    # The back between the posts, in the posts' (tilted) frame.
    rot = pr.rotation("x", -tilt)
    inner = 2 * x - pw + 0.008
    rail_h = rng.uniform(0.05, 0.12)
    y_top = under + bh + ts
    back: list[tuple[str, pr.Mesh, str | None]] = []
    style = str(rng.choice(["slats", "hslats", "board"], p=[0.4, 0.3, 0.3]))
    back.append(("back_top_rail", pr.box((inner, rail_h, pd * 0.8), (0, y_top - rail_h / 2, zb)), None))
    low, high = h + 0.04, y_top - rail_h
    if style == "slats":
        k = int(rng.integers(1, 5))
        sw = min(rng.uniform(0.02, 0.05), inner / (k + 1) * 0.7)
        slat = pr.box((sw, high - low + 0.01, pd * 0.4), (0, (low + high) / 2, zb))
        back.append(("back_rail", pr.box((inner, 0.03, pd * 0.7), (0, low - 0.015, zb)), None))
        back += [("back_slat", slat.moved((-inner / 2 + inner * (i + 1) / (k + 1), 0, 0)), "slat") for i in range(k)]
    elif style == "hslats":
        k = int(rng.integers(1, 4))
        sh = rng.uniform(0.03, 0.06)
        slat = pr.box((inner, sh, pd * 0.5), (0, 0, zb))
        back += [("back_slat", slat.moved((0, low + (high - low) * i / max(k, 1), 0)), "hslat") for i in range(k)]
    else:
        back.append(("back", pr.box((inner, high - low, pd * 0.4), (0, (low + high) / 2, zb)), None))
    for label, mesh, key in back:
        out.add(label, mesh.rotated(rot, pivot), key)
    if rng.random() < 0.35:
        ys = rng.uniform(0.1, 0.2)
        bar = pr.box((pw * 0.4, pw * 0.6, d - 2 * pd + 0.008), (0, ys, 0))
        out.copies("side_stretcher", bar, [(x, 0, 0), (-x, 0, 0)])


def _apron_seat(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    bench = rng.random() < 0.5
    if bench:
        w, d = rng.uniform(0.8, 1.5), rng.uniform(0.3, 0.42)
    else:
        w = d * rng.uniform(1.15, 1.4)  # an oblong stool seat: a square one has no well-defined frame
    extra, lx, s, ys = flatpack_tables.tray_on_legs(
        out, rng, "seat", w, d, h, ts, (0.05, 0.1), (0.0, 0.03), (0.03, 0.05), (0.4, 0.3, 0.3), (0.12, 0.22), 1.0, 0.015
    )
    if extra == "stretchers" and bench:
        out.add("stretcher", pr.box((2 * lx, s * 0.6, s * 0.5), (0, ys, 0)))


def _shell(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    bh = rng.uniform(0.3, 0.45)
    t = rng.uniform(0.012, 0.025)
    under = h - t
    shell = panels.l_profile(d, bh + t, t, w, (2, 1), (0, under, -d / 2), (1, 1))
    out.add("seat_back", shell)
    if rng.random() < 0.55:
        st = rng.uniform(0.02, 0.035)
        rt = rng.uniform(0.03, 0.05)
        lw = rng.uniform(0.03, 0.05)
        sd = distinct(d * rng.uniform(0.85, 1.05), under)
        side = panels.board(
            sd, under + 0.004, st, [(lw, rt, sd - lw, under + 0.004 - rt)], (2, 1), (0, (under + 0.004) / 2, 0)
        )
        x = w / 2 - st / 2 - rng.uniform(0.0, 0.04)
        out.copies("side_frame", side, [(x, 0, 0), (-x, 0, 0)])
    else:
        s = rng.uniform(0.025, 0.04)
        lx, lz = w / 2 - s, d / 2 - s
        leg = fittings.leg(str(rng.choice(fittings.LEG_STYLES)), s, under + 0.004, (0, under + 0.004, 0))
        out.copies("leg", leg, [(sx * lx, 0, sz * lz) for sz in (1, -1) for sx in (-1, 1)])
        if rng.random() < 0.5:
            rail = pr.box((s * 0.5, 0.04, 2 * lz), (0, under - 0.02, 0))
            out.copies("side_rail", rail, [(lx, 0, 0), (-lx, 0, 0)])


def _slotted(out: PartList, rng: np.random.Generator, w: float, d: float, h: float, ts: float) -> None:
    t = rng.uniform(0.015, 0.025)
    under = h - ts
    cut = rng.uniform(0.15, 0.3) * under
    foot = rng.uniform(0.05, 0.09)
    a, b = w * rng.uniform(0.8, 1.0), d * rng.uniform(0.8, 1.0)
    mid = under / 2
    # Board across x slotted from the top, board along z slotted from the bottom up to mid height.
    across = panels.board(
        a, under, t, [(foot, 0, a - foot, cut), (a / 2 - t / 2, mid, a / 2 + t / 2, under)], (0, 1), (0, under / 2, 0)
    )
    along = panels.board(
        b, under, t, [(foot, 0, b - foot, cut), (b / 2 - t / 2, cut, b / 2 + t / 2, mid)], (2, 1), (0, under / 2, 0)
    )
    out.add("base_panel", across)
    out.add("base_panel", along)
    if rng.random() < 0.4:
        out.add("seat", pr.disc(max(w, d) / 2, ts, (0, h - ts / 2 + 0.001, 0)))
    else:
        out.add("seat", pr.box((w, ts, d), (0, h - ts / 2 + 0.001, 0)))
