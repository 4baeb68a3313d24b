"""Stretch: a generated shape scaled by a random factor along each axis (a data-set option).

The generators draw each category's proportions from ranges of their own and keep every box part
away from square (:func:`~spaformer.data.synthetic.parts.distinct`). Real furniture is more
varied: tall, narrow bookcases (a BILLY is 40 cm wide and 202 cm high), square tables and
shelves, deep cabinets. A stretched build (``spaformer data synth --stretch S``) scales all part
meshes of a shape, in the world frame, by ``f = (fx, fy, fz)`` with ``log f`` uniform in
``[-S, S]`` per axis, before the points are sampled, so every record field (frames, groups,
flags, contacts) is built from the stretched meshes by the same code as always.

One convention is kept: the generators lay a shape's long horizontal side along x (tables,
storage; docs/synthetic.md) and nothing in the model's input says which way an object faces, so a
stretch never swaps which of the x and z extents is larger: a draw that would is drawn again
(the first rule, at commit b5ed66c, capped the factor instead, which made many shapes exactly
square in plan). Frames: y up, as the generators'.
"""

from __future__ import annotations

import numpy as np

from spaformer.data.synthetic.parts import Part, ambiguous_copies

STRETCH_ATTEMPTS = 8
ORDER_ATTEMPTS = 16


def shape_extents(parts: list[Part]) -> np.ndarray:
    """Axis-aligned extents (3,) float64 of the union of the parts' meshes (world frame)."""
    v = np.concatenate([p.mesh.vertices for p in parts])
    return v.max(axis=0) - v.min(axis=0)


def stretch_factors(rng: np.random.Generator, extents: np.ndarray, amount: float) -> np.ndarray:
    """Per-axis factors (3,) with ``log f`` uniform in ``[-amount, amount]``, drawn again (the x and
    z factors, up to :data:`ORDER_ATTEMPTS` times) while they would make the shorter horizontal
    side (x or z) of a shape with ``extents`` (3,) the longer one; after that, x and z get the
    same factor. So the factors keep the facing without piling shapes up at square."""
    if amount < 0:
        raise ValueError(f"stretch amount must be >= 0, got {amount!r}")
    f = np.exp(rng.uniform(-amount, amount, size=3))
    ex, ez = float(extents[0]), float(extents[2])
    if ex <= 0 or ez <= 0:
        return f
    for _ in range(ORDER_ATTEMPTS):
        if (ez * f[2] <= ex * f[0]) == (ez <= ex):
            return f
        f[0], f[2] = np.exp(rng.uniform(-amount, amount, size=2))
    f[2] = f[0]
    return f


def stretched(parts: list[Part], factors: np.ndarray) -> list[Part]:
    """The parts with their meshes scaled by ``factors`` (3,) about the world origin."""
    return [Part(p.label, p.mesh.scaled(tuple(float(x) for x in factors)), p.key) for p in parts]


def stretch_parts(parts: list[Part], rng: np.random.Generator, amount: float) -> list[Part]:
    """``parts`` stretched by :func:`stretch_factors` drawn from ``rng``; a draw that leaves copies
    of one prototype with an ambiguous frame (they could land in different geometric groups,
    :func:`~spaformer.data.synthetic.parts.ambiguous_copies`) is redrawn, up to
    :data:`STRETCH_ATTEMPTS` times, after which the parts come back unstretched."""
    if amount == 0:
        return parts
    extents = shape_extents(parts)
    for _ in range(STRETCH_ATTEMPTS):
        out = stretched(parts, stretch_factors(rng, extents, amount))
        if not ambiguous_copies(out):
            return out
    return parts
