"""Pictures of the best and worst shapes of an evaluation (``spaformer evaluate --render N``).

For each of the N best and N worst shapes by part accuracy (:func:`rank_shapes`), the shape is
predicted again on its own (one-shape batch, same order pattern and seed) and scored with
:func:`score_batch`, so the picture, its title and the per-part errors agree with each other (PA
does not depend on the batch; ``paper_compat`` SCD does). Written into ``out_dir``:

- ``{rank}_{shape}.png``: prediction (top row) vs GT (bottom row), three views
  (:func:`render_comparison`), part s of the prediction coloured like its matched GT part;
- ``{rank}_{shape}.html``: the interactive viewer (steps in the assembly order, GT toggle, part
  chamfer per part).

``rank`` is ``best1..bestN`` / ``worst1..worstN``; ``shape`` is the shape id with characters other
than letters, digits, ``-`` and ``.`` replaced by ``_``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from spaformer.data.inputs import ALL_POINTS, InputConfig, shape_seed
from spaformer.data.loader import collate, to_sequence
from spaformer.data.orders import assembly_order
from spaformer.data.store import AssemblyStore
from spaformer.geometry.rotation import apply_pose
from spaformer.scoring.metrics import MetricConfig, ShapeRecord, rank_shapes, score_batch
from spaformer.viz.render import render_comparison
from spaformer.viz.viewer import write_viewer


def safe_name(shape_id: str) -> str:
    """A file-name-safe version of a shape id: ``table/t_01`` -> ``table_t_01``."""
    return re.sub(r"[^A-Za-z0-9.\-]+", "_", shape_id).strip("_") or "shape"


def render_shape(
    predict: Callable, store: AssemblyStore, index: int, order: str, seed: int, out_stem: Path,
    config: MetricConfig | None = None, label: str = "", inputs: InputConfig = ALL_POINTS,
) -> tuple[Path, Path, ShapeRecord]:
    """Predict, score and picture dataset shape ``index``; writes ``out_stem``.png and .html.

    The model reads the shape as evaluation does (``inputs``, the point subset seeded by ``seed``
    and the shape id), so the picture shows the evaluated prediction."""
    a = store[index]
    seq = assembly_order(a, order, seed)
    batch = collate([to_sequence(a, seq, index, inputs, shape_seed(seed, a.shape_id))])
    with torch.no_grad():
        pred = predict(batch).float().cpu()
    rec = score_batch(batch, pred, config or MetricConfig())[0]
    perm = torch.as_tensor(rec.matching, dtype=torch.long)
    pts = batch.points.double()
    pred_parts = apply_pose(pred.double(), pts).numpy()
    gt_parts = apply_pose(batch.poses[perm].double(), pts).numpy()
    # PA and SCD rounded as evaluate's table prints them
    title = (f"{label + ' ' if label else ''}{a.shape_id} ({a.category}, {a.num_parts} parts): "
             f"PA {100 * rec.pa:.2f}%, SCD x1e3 {1000 * rec.scd:.3f}")
    names = [a.part_names[i] if a.part_names else f"part {i}" for i in seq.tolist()]
    correct = np.asarray(rec.part_cd) < (config or MetricConfig()).pa_threshold
    png = render_comparison(pred_parts, gt_parts, out_stem.with_suffix(".png"), title=title, correct=correct,
                            names=names)
    html = write_viewer(out_stem.with_suffix(".html"), pred_parts, np.arange(len(seq)), names=names,
                        gt_parts=gt_parts, errors=np.asarray(rec.part_cd), title=title, correct=correct,
                        metrics={"PA": 100 * rec.pa, "SR": 100.0 * bool(correct.all()), "SCD": 1000 * rec.scd})
    return png, html, rec


def render_ranked(
    predict: Callable, store: AssemblyStore, records: list[ShapeRecord], n: int, order: str, seed: int,
    out_dir: str | os.PathLike, config: MetricConfig | None = None, inputs: InputConfig = ALL_POINTS,
) -> list[Path]:
    """Pictures and viewers of the ``n`` best and ``n`` worst shapes of ``records`` -> the PNGs."""
    if n < 1:
        raise ValueError(f"--render must be >= 1, got {n}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    best, worst = rank_shapes(records, n, "pa")
    written = []
    for kind, recs in (("best", best), ("worst", worst)):
        for k, r in enumerate(recs, 1):
            stem = out / f"{kind}{k}_{safe_name(r.shape_id)}"
            png, _, _ = render_shape(predict, store, r.index, order, seed, stem, config, f"{kind} {k}",
                                     inputs)
            written.append(png)
    return written
