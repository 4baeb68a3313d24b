"""Headless PNG pictures of assembled parts (matplotlib, Agg backend): no display needed.

Every function takes parts as point clouds in one common frame (y up, DESIGN section 2): either
an array (P, N, 3) or a list of P arrays (N_i, 3) (parts may have different point counts). Parts
are drawn as points, one colour per part (:func:`part_colors`), with equal axis scaling and y
shown as up. A view is ``(elev, azim)`` in degrees, as in matplotlib: elevation above the
horizontal plane, azimuth around the vertical axis; ``(20, -60)`` looks at the front (+z) of the
object from its front-right, slightly from above.

Functions (each writes ``out_path`` and returns it as a Path; the picture's size is exactly
``panel_px`` pixels per panel, plus a legend strip where one is asked for):

- :func:`render_assembly`: one shape, several views side by side, each labelled with its view's
  name (:func:`view_name`).
- :func:`render_comparison`: prediction (top row) vs ground truth (bottom row), several views;
  every panel names its row and view; with ``correct`` a legend marks each part correct or wrong.
- :func:`render_steps`: a strip of frames; frame k shows the parts ``order[0..k]`` with the part
  of step k in full colour and bigger, the earlier ones pale. Steps count from 0, as in
  ``poses.json`` and the viewer.
- :func:`contact_sheet`: a grid of many shapes, one panel each, titled.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

Parts = Sequence[np.ndarray] | np.ndarray
View = tuple[float, float]

DEFAULT_VIEWS: tuple[View, ...] = ((20.0, -60.0), (20.0, 30.0), (75.0, -90.0))
_TAB20_ORDER = (0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 1, 3, 5, 7, 9, 11, 13, 15, 17, 19)
_DPI = 100
_LEGEND_ROW_PX = 16
_OK, _BAD = "#1a7f37", "#c62828"  # correct / wrong marks (green / red)
_SECTORS = ("front", "front-right", "right", "back-right", "back", "back-left", "left", "front-left")


def view_name(view: View) -> str:
    """Where a view looks from, in the object's frame (front = +z, right = +x, y up): ``(20, -60)``
    -> ``"front-right"``, ``(20, 30)`` -> ``"back-right"``, elevation >= 60 -> ``"top"``, <= -60
    -> ``"bottom"``.

    The camera of ``(elev, azim)`` sits at display direction ``(cos azim, sin azim)``; display axes
    are world ``(x, -z)`` (see :func:`_draw`), so it sits at world ``x = cos azim``, ``z = -sin azim``.
    """
    elev, azim = view
    if elev >= 60:
        return "top"
    if elev <= -60:
        return "bottom"
    x, z = np.cos(np.radians(azim)), -np.sin(np.radians(azim))
    angle = np.degrees(np.arctan2(x, z)) % 360  # 0 = front (+z), 90 = right (+x)
    return _SECTORS[int(np.round(angle / 45)) % 8]


def part_colors(num_parts: int) -> np.ndarray:
    """(P, 3) float RGB colours in [0, 1], distinct for P <= 20 (matplotlib's tab20, strong tones
    first), then golden-ratio hues. Deterministic: part i always gets the same colour."""
    if num_parts < 0:
        raise ValueError(f"part_colors: number of parts must be >= 0, got {num_parts}")
    cmap = matplotlib.colormaps["tab20"]
    out = []
    for i in range(num_parts):
        if i < 20:
            out.append(cmap(_TAB20_ORDER[i])[:3])
        else:
            h = (i * 0.618033988749895) % 1.0
            out.append(matplotlib.colors.hsv_to_rgb((h, 0.75, 0.85)))
    return np.asarray(out, dtype=np.float64).reshape(num_parts, 3)


def _as_parts(parts: Parts, name: str) -> list[np.ndarray]:
    out = [np.asarray(p, dtype=np.float64) for p in parts]
    if not out:
        raise ValueError(f"{name}: no parts to draw")
    for i, p in enumerate(out):
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"{name}: part {i} must be an (N, 3) point array, got shape {p.shape}")
    return out


def _limits(parts: Sequence[np.ndarray]) -> tuple[np.ndarray, float]:
    """Centre (3,) and half-size of a cube holding all points (world frame)."""
    pts = np.concatenate(parts)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return np.zeros(3), 1.0
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-6) * 1.05


def _draw(
    ax,
    parts: Sequence[np.ndarray],
    colors: np.ndarray,
    view: View,
    center: np.ndarray,
    half: float,
    point_size: float,
    visible: Sequence[int] | None = None,
    title: str | None = None,
    highlight: int | None = None,
) -> None:
    """Draw parts on a 3D axes: world (x, y, z) is shown as (x, -z, y), so y is up (right-handed).

    highlight: a part drawn in full colour with bigger points over the others, which are pale."""
    idx = range(len(parts)) if visible is None else visible
    chunks = [parts[i] for i in idx if i != highlight]
    if chunks:
        pts = np.concatenate(chunks)
        col = np.concatenate([np.repeat(colors[i][None], len(parts[i]), axis=0) for i in idx if i != highlight])
        if highlight is not None:
            col = 0.35 * col + 0.65  # pale: mixed with white
        ax.scatter(pts[:, 0], -pts[:, 2], pts[:, 1], c=col, s=point_size, depthshade=highlight is None,
                   linewidths=0)
    if highlight is not None and highlight in idx:
        h = parts[highlight]
        ax.scatter(h[:, 0], -h[:, 2], h[:, 1], c=np.repeat(colors[highlight][None], len(h), axis=0),
                   s=point_size * 2.5, depthshade=False, linewidths=0)
    c = center
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(-c[2] - half, -c[2] + half)
    ax.set_zlim(c[1] - half, c[1] + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.35)
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_axis_off()
    if title:
        bb = ax.get_position()
        ax.figure.text((bb.x0 + bb.x1) / 2, bb.y1, title, ha="center", va="top", fontsize=8)


def _figure(rows: int, cols: int, panel_px: int, extra_px: int = 0) -> Figure:
    if panel_px < 32:
        raise ValueError(f"panel_px must be >= 32 pixels, got {panel_px}")
    return plt.figure(figsize=(cols * panel_px / _DPI, (rows * panel_px + extra_px) / _DPI), dpi=_DPI)


def _legend_layout(num_parts: int, width_px: int) -> tuple[int, int]:
    """(columns, pixel height) of a part legend strip ``width_px`` wide (about 110 pixels per entry)."""
    ncol = max(1, min(num_parts, width_px // 110))
    return ncol, _LEGEND_ROW_PX * -(-num_parts // ncol) + 6


def _part_legend(fig: Figure, colors: np.ndarray, names: Sequence[str], correct: Sequence[bool], ncol: int,
                 height_px: int) -> None:
    """A strip at the bottom of ``fig``: each part's colour, name and a green tick / red cross."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="s", linestyle="", markersize=7, color=colors[i]) for i in range(len(names))]
    labels = [f"{n} {'✓' if ok else '✗'}" for n, ok in zip(names, correct, strict=True)]
    legend = fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False,
                        handletextpad=0.2, columnspacing=0.8, borderaxespad=0.2,
                        bbox_to_anchor=(0.5, 0.0, 0.0, height_px / (fig.get_figheight() * _DPI)))
    for text, ok in zip(legend.get_texts(), correct, strict=True):
        text.set_color(_OK if ok else _BAD)


def _title_margin(title: str | None, rows: int, panel_px: int) -> float:
    """Share of the figure's height kept free at the top for a figure title (18 pixels)."""
    return 18.0 / (rows * panel_px) if title else 0.0


def _panel(fig: Figure, rows: int, cols: int, k: int, top_margin: float = 0.0, bottom_margin: float = 0.0):
    """The 3D axes of panel ``k`` (row-major) of a rows x cols grid filling the figure between the
    margins (shares of its height)."""
    r, c = divmod(k, cols)
    h = (1.0 - top_margin - bottom_margin) / rows
    return fig.add_axes((c / cols, 1.0 - top_margin - (r + 1) * h, 1.0 / cols, h), projection="3d")


def _save(fig: Figure, out_path: str | os.PathLike, title: str | None) -> Path:
    if title:
        fig.suptitle(title, fontsize=9, y=1.0, va="top")
    out = Path(out_path)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(out, dpi=_DPI, format="png", facecolor="white")
    finally:
        plt.close(fig)
    return out


def _colors(colors: np.ndarray | Sequence | None, p: int, name: str) -> np.ndarray:
    if colors is None:
        return part_colors(p)
    arr = np.asarray(colors, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < p or arr.shape[1] not in (3, 4):
        raise ValueError(f"{name}: colors must be (P, 3) RGB in [0, 1] for {p} parts, got shape {arr.shape}")
    return arr[:, :3]


def render_assembly(
    points_per_part: Parts,
    out_path: str | os.PathLike,
    *,
    colors: np.ndarray | None = None,
    views: Sequence[View] = DEFAULT_VIEWS,
    title: str | None = None,
    panel_px: int = 320,
    point_size: float = 2.0,
) -> Path:
    """Picture one shape's parts from several views side by side.

    points_per_part: (P, N, 3) or P arrays (N_i, 3) in one frame (y up). colors: (P, 3) RGB in
    [0, 1] (default :func:`part_colors`). The PNG is ``len(views) * panel_px`` by ``panel_px``.
    """
    parts = _as_parts(points_per_part, "render_assembly")
    col = _colors(colors, len(parts), "render_assembly")
    center, half = _limits(parts)
    fig = _figure(1, len(views), panel_px)
    top = _title_margin(title, 1, panel_px)
    for k, view in enumerate(views):
        ax = _panel(fig, 1, len(views), k, top)
        _draw(ax, parts, col, view, center, half, point_size, title=view_name(view))
    return _save(fig, out_path, title)


def render_comparison(
    pred_parts: Parts,
    gt_parts: Parts,
    out_path: str | os.PathLike,
    *,
    colors: np.ndarray | None = None,
    views: Sequence[View] = DEFAULT_VIEWS,
    title: str | None = None,
    labels: tuple[str, str] = ("prediction", "ground truth"),
    correct: Sequence[bool] | np.ndarray | None = None,
    names: Sequence[str] | None = None,
    panel_px: int = 280,
    point_size: float = 2.0,
) -> Path:
    """Predicted vs ground-truth assembly: top row prediction, bottom row GT, one column per view.

    pred_parts, gt_parts: P parts each (same order: part i has the same colour in both), in one
    frame. Both rows share the same axis limits (from both shapes); every panel is labelled with its
    row and view (``prediction · front-right``). correct: P flags (the caller applies the metric's
    threshold); then a legend strip under the panels gives each part's colour, name (``names``,
    default ``part i``) and a green tick or a red cross. The PNG is ``len(views) * panel_px`` by
    ``2 * panel_px``, plus the legend's ``16 * rows + 6`` pixels (about 110 pixels per entry).
    """
    pred = _as_parts(pred_parts, "render_comparison (prediction)")
    gt = _as_parts(gt_parts, "render_comparison (ground truth)")
    if len(pred) != len(gt):
        raise ValueError(f"render_comparison: {len(pred)} predicted parts but {len(gt)} ground-truth parts")
    col = _colors(colors, len(gt), "render_comparison")
    for what, values in (("correct flags", correct), ("names", names)):
        if values is not None and len(values) != len(gt):
            raise ValueError(f"render_comparison: {len(values)} {what} for {len(gt)} parts")
    center, half = _limits(list(pred) + list(gt))
    ncol, legend_px = _legend_layout(len(gt), len(views) * panel_px) if correct is not None else (0, 0)
    fig = _figure(2, len(views), panel_px, legend_px)
    height = 2 * panel_px + legend_px
    top = 18.0 / height if title else 0.0
    for row, (parts, label) in enumerate(((pred, labels[0]), (gt, labels[1]))):
        for k, view in enumerate(views):
            ax = _panel(fig, 2, len(views), row * len(views) + k, top, legend_px / height)
            _draw(ax, parts, col, view, center, half, point_size, title=f"{label} · {view_name(view)}")
    if correct is not None:
        part_names = list(names) if names is not None else [f"part {i}" for i in range(len(gt))]
        _part_legend(fig, col, part_names, [bool(c) for c in correct], ncol, legend_px)
    return _save(fig, out_path, title)


def render_steps(
    parts: Parts,
    order: Sequence[int] | np.ndarray,
    out_path: str | os.PathLike,
    *,
    colors: np.ndarray | None = None,
    view: View = DEFAULT_VIEWS[0],
    title: str | None = None,
    columns: int | None = None,
    names: Sequence[str] | None = None,
    panel_px: int = 200,
    point_size: float = 2.0,
) -> Path:
    """Step-by-step assembly strip: frame k shows parts ``order[0..k]`` (all frames share limits).

    parts: P parts in one frame; order: a permutation (or a prefix) of part indices. Frames are laid
    out in rows of ``columns`` (default: all in one row); the PNG is ``columns * panel_px`` by
    ``rows * panel_px``. Part i keeps its colour in every frame; frame k is titled ``step k: NAME``
    (from 0, as ``poses.json`` and the viewer count; names default to ``part i``) and shows the part
    of step k in full colour and bigger, the earlier parts pale.
    """
    pts = _as_parts(parts, "render_steps")
    seq = [int(i) for i in np.asarray(order).reshape(-1)]
    bad = [i for i in seq if not 0 <= i < len(pts)]
    if not seq or bad:
        raise ValueError(f"render_steps: order must list part indices in [0, {len(pts) - 1}], got {seq}")
    col = _colors(colors, len(pts), "render_steps")
    if names is not None and len(names) != len(pts):
        raise ValueError(f"render_steps: {len(names)} names for {len(pts)} parts")
    center, half = _limits(pts)
    cols = min(columns or len(seq), len(seq))
    rows = -(-len(seq) // cols)
    fig = _figure(rows, cols, panel_px)
    top = _title_margin(title, rows, panel_px)
    for k in range(len(seq)):
        ax = _panel(fig, rows, cols, k, top)
        name = names[seq[k]] if names is not None else f"part {seq[k]}"
        _draw(ax, pts, col, view, center, half, point_size, visible=seq[: k + 1], title=f"step {k}: {name}",
              highlight=seq[k])
    return _save(fig, out_path, title)


def contact_sheet(
    items: Sequence[tuple[str, Parts]],
    out_path: str | os.PathLike,
    columns: int = 6,
    *,
    view: View = DEFAULT_VIEWS[0],
    title: str | None = None,
    panel_px: int = 220,
    point_size: float = 1.5,
) -> Path:
    """A grid of shapes, one titled panel each (``items``: (title, parts) pairs), each shape scaled
    to fill its panel. The PNG is ``columns * panel_px`` by ``rows * panel_px``."""
    if not items:
        raise ValueError("contact_sheet: no shapes to draw")
    if columns < 1:
        raise ValueError(f"contact_sheet: columns must be >= 1, got {columns}")
    cols = min(columns, len(items))
    rows = -(-len(items) // cols)
    fig = _figure(rows, cols, panel_px)
    top = _title_margin(title, rows, panel_px)
    for k, (name, parts) in enumerate(items):
        pts = _as_parts(parts, f"contact_sheet item {k} ({name})")
        center, half = _limits(pts)
        ax = _panel(fig, rows, cols, k, top)
        _draw(ax, pts, part_colors(len(pts)), view, center, half, point_size, title=name)
    return _save(fig, out_path, title)
