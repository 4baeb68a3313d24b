"""Evaluate a predictor over a dataset split: the metric report (Markdown + JSON).

``predict`` is any plain callable ``(AssemblyBatch) -> Tensor (T, 7)`` (a trivial predictor of
:mod:`spaformer.scoring.predictors`, or a trained model wrapped by the caller). It receives CPU
batches in assembly order and may return poses on any device; they are scored on the CPU by
:class:`spaformer.scoring.metrics.AssemblyMetrics`.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from torch.utils.data import DataLoader

from spaformer import safety
from spaformer.data.batch import AssemblyBatch
from spaformer.data.inputs import InputConfig
from spaformer.data.loader import AssemblyDataset, collate
from spaformer.data.orders import DEFAULT_ORDER
from spaformer.data.store import AssemblyStore
from spaformer.progress import progress_bar
from spaformer.provenance import provenance
from spaformer.scoring.metrics import (
    METRIC_UNITS,
    MetricConfig,
    ShapeRecord,
    aggregate,
    rank_shapes,
    score_batch,
)

DEFAULT_BATCH_SIZE = 64

_COLUMNS = (
    ("shapes", "shapes", "{:d}"),
    ("parts", "parts", "{:d}"),
    ("SCD", "SCD x1e3", "{:.3f}"),
    ("PA", "PA %", "{:.2f}"),
    ("CA", "CA %", "{:.2f}"),
    ("SR", "SR %", "{:.2f}"),
    ("PA_shape", "PA/shape %", "{:.2f}"),
    ("rot_err_deg", "rot err deg", "{:.2f}"),
    ("rot_err_sym_deg", "rot err sym deg", "{:.2f}"),
    ("trans_rmse", "trans RMSE", "{:.4f}"),
)


def _fmt(value: Any, spec: str) -> str:
    return "–" if value is None else spec.format(value)


def markdown_table(rows: Sequence[tuple[str, dict[str, Any]]], first: str = "") -> str:
    """A Markdown table of summaries (one row per ``(label, summary)``)."""
    head = "| " + " | ".join([first] + [c[1] for c in _COLUMNS]) + " |"
    sep = "|" + "|".join(["---"] + ["---:"] * len(_COLUMNS)) + "|"
    body = ["| " + " | ".join([label] + [_fmt(s.get(k), spec) for k, _, spec in _COLUMNS]) + " |"
            for label, s in rows]
    return "\n".join([head, sep, *body])


@dataclass
class EvaluationReport:
    """The result of :func:`evaluate_dataset`.

    summary: ``{"overall", "per_category", "by_parts"}`` of :func:`spaformer.scoring.metrics.aggregate`
    (SCD x1000; PA, CA, SR, PA_shape in %); records: one :class:`ShapeRecord` per shape in evaluation
    order; meta: what was evaluated and how (dataset, split, order, predictor, protocol, timing).
    """

    summary: dict[str, Any]
    records: list[ShapeRecord]
    meta: dict[str, Any] = field(default_factory=dict)

    def ranked(self, n: int = 5, key: str = "pa") -> tuple[list[ShapeRecord], list[ShapeRecord]]:
        """The ``n`` best and worst shapes (see :func:`spaformer.scoring.metrics.rank_shapes`)."""
        return rank_shapes(self.records, n, key)

    def to_markdown(self) -> str:
        m = self.meta
        title = f"# Evaluation of `{m.get('predictor', '?')}`"
        lines = [title, ""]
        info = [f"dataset `{m.get('dataset', '?')}`", f"split `{m.get('split', '?')}`",
                f"order `{m.get('order', '?')}`", f"protocol `{m.get('protocol', '?')}`"]
        if "seconds" in m:
            info.append(f"{m['seconds']:.1f} s")
        lines += [", ".join(info), ""]
        lines += [markdown_table([("overall", self.summary["overall"])]), ""]
        s = self.summary
        lines += ["## By part count", "", markdown_table(list(s["by_parts"].items()), "parts"), ""]
        lines += ["## Per category", "", markdown_table(list(s["per_category"].items()), "category"), ""]
        lines += ["Units: " + "; ".join(f"{k}: {v}" for k, v in METRIC_UNITS.items()) + ".", ""]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        return {"meta": self.meta, "summary": self.summary, "units": METRIC_UNITS,
                "shapes": [r.to_dict() for r in self.records]}

    def write(self, out_dir: str | os.PathLike) -> tuple[Path, Path]:
        """Write ``metrics.md`` and ``metrics.json`` into the report directory ``out_dir``, under its
        lock (:class:`spaformer.safety.DirLock`). A new, empty or report-only ``out`` is published as a
        whole: both files are written into ``<out>.tmp``, which replaces ``out`` in one rename. Into a
        directory that also holds other files (never deleted) the two are replaced one at a time."""
        out = Path(out_dir)
        if out.exists() and not out.is_dir():
            raise FileExistsError(f"--out {out}: is a file, not a directory")
        try:
            out.absolute().parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OSError(f"cannot create the report directory {out}: {e.strerror}") from e
        with safety.DirLock.beside(out, "--out"):
            if out.exists() and not safety.is_empty_dir(out) and not safety.owns(out, safety.REPORT_DIR):
                _write_atomic(out / "metrics.json", (json.dumps(self.to_json(), indent=1, default=str) + "\n").encode())
                _write_atomic(out / "metrics.md", self.to_markdown().encode())
                return out / "metrics.md", out / "metrics.json"
            tmp = safety.fresh_temporary(out, safety.REPORT_DIR)
            try:
                _write_atomic(tmp / "metrics.md", self.to_markdown().encode())
                _write_atomic(tmp / "metrics.json", (json.dumps(self.to_json(), indent=1, default=str) + "\n").encode())
                safety.publish(tmp, out, safety.REPORT_DIR, "spaformer evaluate")
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        return out / "metrics.md", out / "metrics.json"


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _check_output(pred: Any, batch: AssemblyBatch) -> Tensor:
    if not isinstance(pred, Tensor):
        raise TypeError(f"the predictor returned {type(pred).__name__}, expected a tensor of poses")
    if pred.shape != (batch.num_parts, 7):
        raise ValueError(f"the predictor returned poses of shape {tuple(pred.shape)} for a batch of "
                         f"{batch.num_parts} parts; expected ({batch.num_parts}, 7)")
    return pred.detach().to("cpu", torch.float32)


def _score_all(
    batches: Iterable[AssemblyBatch], predict: Callable[[AssemblyBatch], Tensor], cfg: MetricConfig, jobs: int
) -> list[ShapeRecord]:
    """Predict each batch in this thread and score it (in ``jobs`` threads), keeping batch order."""
    records: list[ShapeRecord] = []
    if jobs == 1:
        with torch.no_grad():
            for batch in batches:
                records.extend(score_batch(batch, _check_output(predict(batch), batch), cfg))
        return records
    pending: deque[Future] = deque()
    with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="score") as pool:
        try:
            for batch in batches:
                with torch.no_grad():
                    pred = _check_output(predict(batch), batch)
                pending.append(pool.submit(score_batch, batch, pred, cfg))
                while len(pending) > 2 * jobs:  # bounded memory: a few batches in flight
                    records.extend(pending.popleft().result())
            while pending:
                records.extend(pending.popleft().result())
        finally:
            for f in pending:
                f.cancel()
    return records


def evaluate_dataset(
    predict: Callable[[AssemblyBatch], Tensor],
    store: AssemblyStore,
    split: str | None = "test",
    order: str = DEFAULT_ORDER,
    batch_size: int = DEFAULT_BATCH_SIZE,
    paper_compat: bool = False,
    progress: bool = True,
    *,
    config: MetricConfig | None = None,
    categories: Sequence[str] | None = None,
    num_parts: tuple[int, int] | None = None,
    inputs: InputConfig | None = None,
    seed: int = 0,
    predictor_name: str = "",
    num_workers: int = 0,
    jobs: int = 1,
) -> EvaluationReport:
    """Score ``predict`` on every shape of ``split`` (None: all shapes) in assembly ``order``.

    batch_size: shapes per batch (only the ``paper_compat`` SCD depends on it). config: metric
    options (defaults: :class:`MetricConfig` with ``paper_compat``); categories: restrict to these;
    num_parts: restrict to shapes with ``lo <= parts <= hi``; inputs: how the model's points are
    drawn (:mod:`spaformer.data.inputs`; default every stored point; metrics always use them all).
    num_workers: data-loading processes. jobs: batches scored at once in threads (the nearest-
    neighbour searches release the GIL); ``predict`` always runs in the calling thread, and the
    numbers do not depend on ``jobs``. Returns an :class:`EvaluationReport`.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    cfg = config or MetricConfig(paper_compat=paper_compat)
    if config is not None and paper_compat != config.paper_compat and paper_compat:
        raise ValueError("paper_compat=True contradicts the given MetricConfig(paper_compat=False)")
    dataset = AssemblyDataset(store, split, order, seed, categories, num_parts,
                              inputs=inputs if inputs is not None else InputConfig())
    if len(dataset) == 0:
        chosen = (f" of categories {', '.join(categories)}" if categories else "") + (
            f" with {num_parts[0]} to {num_parts[1]} parts" if num_parts else "")
        raise ValueError(f"{store.root}: split {split!r} has no shapes{chosen} to evaluate")
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate,
                        num_workers=num_workers)
    start = time.perf_counter()
    batches = progress_bar(loader, desc="evaluate", unit="batch", disable=not progress)
    records = _score_all(batches, predict, cfg, jobs)
    seconds = time.perf_counter() - start
    meta = {
        "predictor": predictor_name or getattr(predict, "__name__", type(predict).__name__),
        "dataset": str(store.root),
        "split": split,
        "order": order,
        "protocol": "paper_compat" if cfg.paper_compat else "spaformer",
        "batch_size": batch_size,
        "jobs": jobs,
        "categories": list(categories) if categories else None,
        "num_parts": list(num_parts) if num_parts else None,
        "inputs": asdict(dataset.inputs),
        "metric_config": asdict(cfg),
        "seconds": seconds,
        "seed": seed,
        "data_hash": store.content_hash(),
        **provenance(),
    }
    return EvaluationReport(aggregate(records, cfg.large_shape_parts), records, meta)
