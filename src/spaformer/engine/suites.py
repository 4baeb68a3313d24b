"""Running a benchmark suite: every run once per seed, resumable, one progress line each.

A suite is data (a YAML file, :mod:`spaformer.engine.suite_spec`); its report is
:mod:`spaformer.engine.suite_report`. This module trains and evaluates: :func:`run_suite`.

Layout of a suite directory::

    runs/<run>/seed-<s>/               the run directory of one seed (see spaformer.engine.trainer)
    runs/<run>/seed-<s>/eval/<split>/  its test report (metrics.md, then metrics.json: the marker
                                       that the run is finished)
    report/                            README.md, results.json, PNG charts (write_report)
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spaformer.engine.config import ExperimentConfig
from spaformer.engine.suite_report import collect_results, duration, write_report
from spaformer.engine.suite_spec import (
    METRICS,
    Budget,
    Encoder,
    RunSpec,
    Suite,
    TableSpec,
    builtin_suites,
    get_suite,
    load_suite,
    report_file_of,
    run_dir_of,
    split_overrides,
    suite_listing,
)

__all__ = ["METRICS", "Budget", "Encoder", "RunOutcome", "RunSpec", "Suite", "TableSpec", "builtin_suites",
           "collect_results", "evaluate_on_test", "get_suite", "load_suite", "report_file_of", "run_dir_of",
           "run_suite", "split_overrides", "suite_listing", "write_report"]


@dataclass
class RunOutcome:
    """What :func:`run_suite` did with one seed of one run: ``status`` is ``skipped`` (already
    finished), ``trained``, ``resumed``, ``evaluated`` (its training had finished) or ``failed``;
    ``updates``: optimizer updates made now; ``seconds``: time spent."""

    spec: RunSpec
    seed: int
    status: str
    updates: int
    seconds: float
    test_pa: float | None = None
    error: str = ""


def _last_epoch(run_dir: Path) -> int | None:
    """The 0-based epoch of ``checkpoints/last`` (None when the run has no complete last checkpoint;
    an interrupted save counts as its newest complete checkpoint, which ``--resume`` recovers)."""
    from spaformer.engine.checkpoint import newest_complete

    found = newest_complete(run_dir / "checkpoints" / "last")
    if found is None:
        return None
    return int(json.loads((found / "checkpoint.json").read_text())["epoch"])


def evaluate_on_test(cfg: ExperimentConfig, checkpoint: Path, out_dir: Path) -> dict[str, Any]:
    """Score ``checkpoint`` on the test split of the run's data, categories and order; write
    ``metrics.md`` and ``metrics.json`` into ``out_dir`` and return the summary."""
    from spaformer.data.inputs import InputConfig
    from spaformer.data.store import open_dataset
    from spaformer.engine.evaluator import evaluate_dataset
    from spaformer.engine.inference import checkpoint_predictor

    predict, info = checkpoint_predictor(checkpoint, cfg.train.device)
    report = evaluate_dataset(
        predict,
        open_dataset(cfg.data.path),
        cfg.data.test_split,
        cfg.data.order,
        batch_size=cfg.train.eval_batch_size,
        progress=False,
        categories=cfg.data.categories,
        seed=cfg.train.seed,
        predictor_name=str(checkpoint),
        inputs=InputConfig(**info["inputs"]),
    )
    report.meta["checkpoint"] = info
    report.write(out_dir)
    return report.summary


def _updates_per_epoch(cfg: ExperimentConfig) -> int:
    shapes = cfg.data.epoch_shapes
    return -(-shapes // cfg.train.batch_size) if shapes else 0


def _train_and_evaluate(
    spec: RunSpec, seed: int, cfg: ExperimentConfig, run_dir: Path, report: Path, log: Callable[[str], None]
) -> RunOutcome:
    from spaformer.engine.trainer import Trainer

    t0 = time.perf_counter()
    last = _last_epoch(run_dir)
    done = last is not None and last + 1 >= cfg.train.epochs
    status, epochs = "trained", cfg.train.epochs
    if last is not None:
        status, epochs = ("evaluated", 0) if done else ("resumed", cfg.train.epochs - (last + 1))
    if not done:
        Trainer(cfg, run_dir=run_dir, resume=last is not None, overwrite=last is None, log=log).fit()
    best = run_dir / "checkpoints" / "best"
    checkpoint = best if (best / "checkpoint.json").is_file() else run_dir / "checkpoints" / "last"
    summary = evaluate_on_test(cfg, checkpoint, report.parent)
    return RunOutcome(spec, seed, status, epochs * _updates_per_epoch(cfg), time.perf_counter() - t0,
                      summary["overall"].get("PA"))


def _progress_line(k: int, n: int, o: RunOutcome) -> str:
    pa = "–" if o.test_pa is None else f"{o.test_pa:.1f}"
    head = f"[{k}/{n}] {o.spec.name} seed {o.seed}: "
    if o.status == "skipped":
        return head + f"finished earlier (skipped), test PA {pa}"
    if o.status == "failed":
        return head + f"FAILED after {duration(o.seconds)}: {o.error}"
    if o.status == "evaluated":
        return head + f"training had finished, evaluated in {duration(o.seconds)}, test PA {pa}"
    verb = "resumed, trained" if o.status == "resumed" else "trained"
    return head + f"{verb} {o.updates} updates in {duration(o.seconds)}, test PA {pa}"


def run_suite(
    suite: Suite,
    suite_dir: str | os.PathLike,
    *,
    only: Sequence[str] | None = None,
    overrides: Sequence[str] = (),
    log: Callable[[str], None] = print,
    epoch_log: Callable[[str], None] | None = None,
) -> list[RunOutcome]:
    """Run (train + evaluate on the test split) every seed of the runs of ``suite`` named in ``only``
    (all by default) into ``suite_dir/runs/<name>/seed-<s>``, printing one line per run and seed.

    Resumable: a seed with a test report is skipped; one with a ``checkpoints/last`` before its last
    epoch is resumed (exactly, see the trainer); a finished training that was not evaluated is only
    evaluated; anything else is trained from scratch (a partial directory is replaced).
    ``overrides`` (``section.key=value``) apply to every run's config, e.g. ``data.path=DIR``; they
    may not touch what the budget and encoder set (apply ``budget.*`` / ``encoder.*`` with
    :meth:`Suite.with_overrides`). Every config is checked before anything runs. A run whose training
    fails (e.g. a NaN loss) is reported and the suite goes on. Returns one :class:`RunOutcome` per
    run and seed.
    """
    from spaformer.engine.trainer import TrainingError

    specs = suite.select(only)
    base = ("train.progress=false", *overrides)
    jobs = [(s, seed) for s in specs for seed in suite.budget.seeds]
    configs = [suite.run_config(s, seed, (*base, f"train.out_dir={run_dir_of(suite_dir, s, seed)}"))
               for s, seed in jobs]
    outcomes = []
    for k, ((spec, seed), cfg) in enumerate(zip(jobs, configs, strict=True), 1):
        run_dir = run_dir_of(suite_dir, spec, seed)
        report = report_file_of(run_dir, cfg.data.test_split)
        if report.is_file():
            pa = json.loads(report.read_text())["summary"]["overall"].get("PA")
            outcome = RunOutcome(spec, seed, "skipped", 0, 0.0, pa)
        else:
            t0 = time.perf_counter()
            try:
                outcome = _train_and_evaluate(spec, seed, cfg, run_dir, report, epoch_log or (lambda s: None))
            except TrainingError as e:
                outcome = RunOutcome(spec, seed, "failed", 0, time.perf_counter() - t0, error=str(e))
        log(_progress_line(k, len(jobs), outcome))
        outcomes.append(outcome)
    return outcomes
