"""Evaluate a trained checkpoint into a report directory: metric tables and pictures.

``evaluate_run`` scores a checkpoint on a split with :func:`spaformer.engine.evaluator.evaluate_dataset`
and writes, next to the checkpoint's run (``<run>/eval/<split>/``): ``metrics.md``, ``metrics.json``
(with one record per shape) and, when asked, ``renders/``: PNGs and viewer pages of the N best
and N worst shapes by part accuracy (:mod:`spaformer.engine.renders`).
"""

from __future__ import annotations

import os
from pathlib import Path

from spaformer.data.inputs import InputConfig
from spaformer.data.store import check_output_not_over_inputs, open_dataset
from spaformer.engine.checkpoint import resolve_checkpoint_dir
from spaformer.engine.evaluator import evaluate_dataset
from spaformer.engine.inference import checkpoint_predictor
from spaformer.engine.renders import render_ranked
from spaformer.scoring.metrics import MetricConfig


def default_report_dir(info: dict, split: str) -> Path:
    """``<run>/eval/<split>`` for a trained checkpoint; ``runs/eval/<name>/<split>`` (in the current
    directory) for shipped weights, so that nothing is ever written into the installed package."""
    if info.get("shipped"):
        return Path("runs") / "eval" / info["shipped"] / split
    return Path(info["run_dir"]) / "eval" / split


def evaluate_run(
    checkpoint: str | os.PathLike,
    data_dir: str | os.PathLike | None = None,
    split: str = "test",
    *,
    render: int = 0,
    out_dir: str | os.PathLike | None = None,
    order: str | None = None,
    device: str = "auto",
    batch_size: int = 64,
    paper_compat: bool = False,
    progress: bool = True,
    print_table: bool = True,
) -> Path:
    """Evaluate ``checkpoint`` on ``split`` of ``data_dir`` (default: the data it was trained on);
    write the report (and ``render`` best/worst pictures) and return the report directory."""
    predict, info = checkpoint_predictor(checkpoint, device)
    data = data_dir or info.get("data_path")
    if data is None:
        raise ValueError(f"checkpoint {checkpoint} does not record its dataset; pass the dataset directory")
    out = Path(out_dir) if out_dir else default_report_dir(info, split)
    ckpt_dir = resolve_checkpoint_dir(checkpoint) if Path(checkpoint).exists() else None
    check_output_not_over_inputs(out, [data, ckpt_dir], "--out")  # never into the dataset or checkpoint
    store = open_dataset(data)
    pattern = order or info.get("order") or "diagonal"
    report = evaluate_dataset(predict, store, split, pattern, batch_size, paper_compat, progress=progress,
                              config=MetricConfig(paper_compat=paper_compat), predictor_name=str(checkpoint),
                              inputs=InputConfig(**info["inputs"]))
    report.meta["checkpoint"] = info
    report.write(out)
    if print_table:
        print(report.to_markdown())
    if render > 0:
        render_ranked(predict, store, report.records, render, pattern, 0, out / "renders",
                      inputs=InputConfig(**info["inputs"]))
    return out
