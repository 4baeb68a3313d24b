"""Flat-pack beds: head and foot boards that include their legs, side rails, slats.

Kinds (:data:`KINDS`):
- ``frames``: a headboard and a footboard, each one board with two legs (a U-frame: solid, with a
  window or with a cut-out between the legs), two side rails, an optional centre beam, slats and an
  optional mattress.
- ``posts``: four separate posts, a head panel and a foot panel between them, side rails, slats.
- ``platform``: a base ring of four boards as one part, a deck board, a headboard with a cut-out
  and a mattress.

Layout as in :mod:`.furnishings`: y up, floor y = 0, the head at -z.
"""

from __future__ import annotations

import numpy as np

from spaformer.data.synthetic import panels
from spaformer.data.synthetic import primitives as pr
from spaformer.data.synthetic.parts import Part, PartList

KINDS = ("frames", "posts", "platform")


def bed(rng: np.random.Generator, kind: str | None = None) -> list[Part]:
    """One random flat-pack bed (2..20 parts); ``kind``: one of :data:`KINDS` (default: drawn)."""
    out = PartList()
    if kind is None:
        kind = str(rng.choice(KINDS, p=[0.45, 0.35, 0.2]))
    elif kind not in KINDS:
        raise ValueError(f"unknown bed kind {kind!r} (choose from {', '.join(KINDS)})")
    w = rng.uniform(0.9, 1.8)
    length = rng.uniform(1.95, 2.15)
    rail_y = rng.uniform(0.18, 0.35)  # top of the side rails
    rh = rng.uniform(0.1, 0.2)
    bt = rng.uniform(0.02, 0.04)
    if kind == "platform":
        _platform(out, rng, w, length, rail_y, bt)
        return out.parts
    head_h = rail_y + rng.uniform(0.4, 0.8)
    foot_h = rail_y + rng.uniform(0.05, 0.35)
    pw = rng.uniform(0.05, 0.09)
    zh, zf = -length / 2 - bt / 2, length / 2 + bt / 2
    if kind == "frames":
        for label, hh, z in (("headboard", head_h, zh), ("footboard", foot_h, zf)):
            style = str(rng.choice(["solid", "window", "open"]))
            rails = [(rail_y - rh, hh)]
            holes = panels.frame_holes(w + 2 * pw, hh, pw, rails)
            if style == "window" and hh - rail_y > 0.25:
                holes.append((pw + 0.08, rail_y + 0.08, w + pw - 0.08, hh - 0.08))
            elif style == "open":
                holes = panels.frame_holes(w + 2 * pw, hh, pw, [(rail_y - rh, rail_y), (hh - 0.1, hh)])
            out.add(label, panels.board(w + 2 * pw, hh, bt, holes, (0, 1), (0, hh / 2, z)))
    else:
        post = pr.box((pw, head_h, pw * 0.6), (0, head_h / 2, 0))
        foot_post = pr.box((pw, foot_h, pw * 0.6), (0, foot_h / 2, 0))
        x = w / 2 + pw / 2
        out.copies("post", post, [(x, 0, zh), (-x, 0, zh)])
        out.copies("foot_post", foot_post, [(x, 0, zf), (-x, 0, zf)])
        ph = head_h - rail_y + rh - 0.05
        out.add("headboard", pr.box((w + 0.008, ph, bt), (0, rail_y - rh + ph / 2, zh)))
        fh = foot_h - rail_y + rh - 0.02
        out.add("footboard", pr.box((w + 0.008, fh, bt), (0, rail_y - rh + fh / 2, zf)))
    rt = rng.uniform(0.02, 0.035)
    rail = pr.box((rt, rh, length + 0.008), (0, rail_y - rh / 2, 0))
    xr = w / 2 - rt / 2
    out.copies("side_rail", rail, [(xr, 0, 0), (-xr, 0, 0)])
    if w > 1.3 and rng.random() < 0.6:
        out.add("center_beam", pr.box((0.05, rh * 0.7, length + 0.008), (0, rail_y - rh * 0.35 - 0.02, 0)))
    k = int(rng.integers(0, 9))
    sw = rng.uniform(0.05, 0.09)
    slat = pr.box((w - 2 * rt + 0.006, 0.015, sw), (0, rail_y - 0.03, 0))
    out.copies("slat", slat, [(0, 0, -length / 2 + length * (i + 0.5) / k) for i in range(k)])
    if rng.random() < 0.5:
        mt = rng.uniform(0.12, 0.22)
        out.add("mattress", pr.box((w - 0.02, mt, length - 0.02), (0, rail_y + mt / 2 - 0.01, 0)))
    return out.parts


def _platform(out: PartList, rng: np.random.Generator, w: float, length: float, rail_y: float, bt: float) -> None:
    out.add("frame", panels.ring_frame(w, length, rail_y, bt, (0, rail_y / 2, 0)))
    out.add("deck", pr.box((w - 2 * bt + 0.006, 0.018, length - 2 * bt + 0.006), (0, rail_y - 0.02, 0)))
    hh = rail_y + rng.uniform(0.4, 0.8)
    holes = []
    if rng.random() < 0.6:  # a shelf niche or a decorative cut-out
        holes.append((0.15, rail_y + 0.12, w - 0.15, hh - 0.1))
    out.add(
        "headboard", panels.board(w + 0.04, hh, bt * 1.5, holes, (0, 1), (0, hh / 2, -length / 2 - bt * 0.75 + 0.002))
    )
    mt = rng.uniform(0.12, 0.22)
    out.add("mattress", pr.box((w - 2 * bt, mt, length - 2 * bt), (0, rail_y + mt / 2 - 0.005, 0)))
    if rng.random() < 0.4:
        out.add(
            "footboard", pr.box((w, rail_y * 0.6, bt), (0, rail_y * 1.3 - rail_y * 0.3, length / 2 + bt / 2 - 0.002))
        )
