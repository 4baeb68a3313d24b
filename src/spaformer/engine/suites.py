"""Benchmark suites as data: named lists of runs (a config plus overrides) and the tables they fill.

A :class:`Suite` is a name, a description, the report tables it fills (:class:`TableSpec`) and its
runs (:class:`RunSpec`). Each run is one experiment: a built-in config (or a path), an optional
replacement of the whole ``model`` section (baselines take their own options, so a run that switches
``model.name`` gives the whole section), and dotted overrides. A run is a row of one report table
and fills one or more of its cells: ``cells`` maps a column label to the key of the run's test
summary that fills it (``"overall"`` or a category name of ``per_category``).

The suites mirror the paper's tables (see docs/benchmarks.md):

- ``paper-ablations``: generator (parallel vs autoregressive, Table), the five order patterns and
  the seven encoding combinations (Chair);
- ``paper-comparison``: SPAFormer vs global, lstm, dgl, rgl-net and the vanilla transformer on
  Chair, Table, StorageFurniture and the 18 daily-object categories (one model per column);
- ``multitask-vs-specific``: one model on all 21 categories vs one model per category.

Each has a ``-quick`` variant: the quickstart config on the synthetic quickstart set with few epochs,
sized (from the quickstart set's ~30 s per epoch on this 2-core machine) to about 100 epochs of
quickstart-size training per suite.

The suite definitions are data. :func:`run_config` turns a run into a validated
:class:`~spaformer.engine.config.ExperimentConfig`, :func:`run_suite` runs a suite (resumable, one
progress line per run) and :func:`write_report` writes its report directory.
"""

from __future__ import annotations

import difflib
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spaformer.data.categories import CATEGORIES, DAILY
from spaformer.engine.config import (
    ConfigError,
    ExperimentConfig,
    config_from_dict,
    merge,
    parse_overrides,
    read_config_file,
)

METRICS = ("SCD", "PA", "CA", "SR")

ALL_CATEGORIES = CATEGORIES
ORDERS = ("random", "top_to_bottom", "bottom_to_top", "descending_size", "diagonal")
# The seven encoding combinations of the paper's Table 3: (file suffix, OEnc, REnc, SEnc).
ENCODINGS = (
    ("1-none", False, False, False),
    ("2-r", False, True, False),
    ("3-s", False, False, True),
    ("4-o", True, False, False),
    ("5-or", True, True, False),
    ("6-os", True, False, True),
    ("7-ors", True, True, True),
)
BASELINES = ("global", "lstm", "dgl", "rgl-net")


@dataclass(frozen=True)
class TableSpec:
    """One report table. Rows are runs' ``row`` labels, columns their ``cells`` labels, each cell
    shows ``metrics``; ``transpose`` puts the columns down the side (for many categories)."""

    key: str
    title: str
    caption: str = ""
    metrics: tuple[str, ...] = METRICS
    transpose: bool = False
    row_header: str = "method"


@dataclass(frozen=True)
class RunSpec:
    """One experiment of a suite.

    name: unique in the suite (its run directory). config: a built-in config name or a path.
    model: when given, replaces the config's whole ``model`` section (with ``name``). overrides:
    dotted ``section.key=value`` strings applied after. table / row: the report table and row label.
    cells: ``(column label, summary key)`` pairs; the key is ``"overall"`` or a category.
    flags: check-mark columns of the row, e.g. ``(("OEnc", True), ...)``.
    """

    name: str
    config: str
    overrides: tuple[str, ...] = ()
    model: Mapping[str, Any] | None = None
    table: str = "results"
    row: str = ""
    cells: tuple[tuple[str, str], ...] = (("all", "overall"),)
    flags: tuple[tuple[str, bool], ...] = ()

    @property
    def label(self) -> str:
        return self.row or self.name


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    tables: tuple[TableSpec, ...]
    runs: tuple[RunSpec, ...]
    quick: bool = False
    estimate: str = ""
    # The dataset of every run when --data is not given: "" (each config's data.path, or for a quick
    # suite the synthetic quickstart set, built if missing) or a directory that must exist.
    data: str = ""
    # How to build ``data`` when it is missing (shown in the error).
    data_hint: str = ""

    @property
    def summary(self) -> str:
        """The one-line description, marking a quick CPU variant."""
        where = f"{self.data}" if self.data else "synthetic set"
        quick = f" [quick CPU variant: quickstart config, {where}]" if self.quick else ""
        return self.description + quick

    def __post_init__(self) -> None:
        names = [r.name for r in self.runs]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"suite {self.name!r}: run names used twice: {', '.join(dupes)}")
        keys = {t.key for t in self.tables}
        for r in self.runs:
            if r.table not in keys:
                raise ValueError(
                    f"suite {self.name!r}: run {r.name!r} names table {r.table!r}, which the "
                    f"suite does not define ({', '.join(sorted(keys))})"
                )

    def select(self, only: Sequence[str] | None) -> list[RunSpec]:
        """The runs named in ``only`` (all when None), in suite order; unknown names are an error."""
        if not only:
            return list(self.runs)
        known = [r.name for r in self.runs]
        for name in only:
            if name not in known:
                close = difflib.get_close_matches(name, known, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise KeyError(f"suite {self.name!r} has no run {name!r}{hint}; its runs: {', '.join(known)}")
        return [r for r in self.runs if r.name in set(only)]


def run_config(spec: RunSpec, extra: Sequence[str] = ()) -> ExperimentConfig:
    """The validated experiment config of ``spec``, with ``extra`` overrides applied last (e.g. the
    suite's data path and run directory); errors name the run."""
    try:
        raw = read_config_file(spec.config)
        if spec.model is not None:
            raw["model"] = dict(spec.model)
        raw = merge(raw, parse_overrides([*spec.overrides, *extra]))
        return config_from_dict(raw)
    except ConfigError as e:
        raise ConfigError(f"run {spec.name!r} ({spec.config}): {e}") from e


def _cats(categories: Sequence[str]) -> str:
    return f"data.categories=[{','.join(categories)}]"


# -- the suites ----------------------------------------------------------------------------------
_QUICK = "quickstart"
_PAPER_WIDTHS = [64, 64, 64, 128, 1024]
_QUICK_WIDTHS = [64, 128, 256]
_NO_ENCODINGS = (
    "model.order_encoding=false",
    "model.relation_encoding=false",
    "model.symmetry_encoding=false",
)


def _ablations(quick: bool) -> Suite:
    epochs = ("train.epochs=20",) if quick else ()
    tables = (
        TableSpec(
            "generator", "Generator variants (the paper's Table 1, Table category)", row_header="generator"
        ),
        TableSpec(
            "order", "Assembly order patterns (the paper's Table 2, Chair category)", row_header="order"
        ),
        TableSpec(
            "encodings", "Encoding combinations (the paper's Table 3, Chair category)", row_header="row"
        ),
    )
    runs: list[RunSpec] = []
    for gen in ("parallel", "autoregressive"):
        cfg, ov = (
            (_QUICK, (*epochs, _cats(["Table"]), f"model.generator={gen}"))
            if quick
            else (f"ablations/generator-{gen}", ())
        )
        runs.append(
            RunSpec(f"generator-{gen}", cfg, ov, table="generator", row=gen, cells=(("Table", "overall"),))
        )
    for order in ORDERS:
        cfg, ov = (
            (_QUICK, (*epochs, _cats(["Chair"]), f"data.order={order}"))
            if quick
            else (f"ablations/order-{order}", ())
        )
        runs.append(
            RunSpec(f"order-{order}", cfg, ov, table="order", row=order, cells=(("Chair", "overall"),))
        )
    for suffix, o, r, s in ENCODINGS:
        flags = (("OEnc", o), ("REnc", r), ("SEnc", s))
        enc = tuple(
            f"model.{k}_encoding={str(v).lower()}"
            for k, v in (("order", o), ("relation", r), ("symmetry", s))
        )
        cfg, ov = (
            (_QUICK, (*epochs, _cats(["Chair"]), *enc)) if quick else (f"ablations/encodings-{suffix}", ())
        )
        runs.append(
            RunSpec(
                f"encodings-{suffix}",
                cfg,
                ov,
                table="encodings",
                row=suffix,
                flags=flags,
                cells=(("Chair", "overall"),),
            )
        )
    name = "paper-ablations" + ("-quick" if quick else "")
    if quick:
        est = (
            "14 runs x 20 epochs on one category (Chair/Table, about a quarter of the quickstart set): "
            "about 70-80 quickstart-size epochs"
        )
    else:
        est = "14 runs x 800 epochs at paper size on PartNet-Assembly: GPU days"
    return Suite(
        name,
        "Generator variants, order patterns and encoding combinations (paper Tables 1-3)",
        tables,
        tuple(runs),
        quick,
        est,
    )


# (column label, paper config, categories) of the comparison's category groups.
_COMPARISON_COLUMNS = (
    ("Chair", "paper/chair", ("Chair",)),
    ("Table", "paper/table", ("Table",)),
    ("Storage", "paper/storage", ("StorageFurniture",)),
    ("Daily", "paper/daily", DAILY),
)
_FURNITURE_COLUMNS = _COMPARISON_COLUMNS[:3]

# The PartNet-structure set of docs/shapeassembly.md: programs under ../shared (non-commercial
# licence), so it is never built automatically.
_SHAPEASSEMBLY_BUILD = (
    "build it from the ShapeAssembly programs (see docs/shapeassembly.md): "
    "spaformer data shapeassembly PROGRAMS_DIR --partnet-splits ../shared/data/partnet_samples/stats --out {data}"
)
SHAPEASSEMBLY_QUICK_DATA = "data/shapeassembly-quick"
SHAPEASSEMBLY_DATA = "data/shapeassembly"


def _comparison(quick: bool, shapeassembly: bool = False) -> Suite:
    widths = _QUICK_WIDTHS if quick else _PAPER_WIDTHS
    epochs = ("train.epochs=10",) if quick else ()
    columns = _FURNITURE_COLUMNS if shapeassembly else _COMPARISON_COLUMNS
    methods: list[tuple[str, str, Mapping[str, Any] | None, tuple[str, ...]]] = [
        ("SPAFormer", "spaformer", None, ())
    ]
    for b in BASELINES:
        methods.append(
            (b, b, {"name": b, "max_parts": 20, "pointnet_widths": widths, "feature_dim": 256}, ())
        )
    methods.append(
        ("vanilla-transformer", "vanilla", None, ("model.name=vanilla-transformer", *_NO_ENCODINGS))
    )
    runs = []
    for label, slug, model, ov in methods:
        for column, paper_cfg, cats in columns:
            cfg, base_ov = (_QUICK, (*epochs, _cats(cats))) if quick else (paper_cfg, ())
            runs.append(
                RunSpec(
                    f"{slug}-{column.lower()}",
                    cfg,
                    (*base_ov, *ov),
                    model=model,
                    table="comparison",
                    row=label,
                    cells=((column, "overall"),),
                )
            )
    if shapeassembly:
        data = SHAPEASSEMBLY_QUICK_DATA if quick else SHAPEASSEMBLY_DATA
        tables = (
            TableSpec(
                "comparison",
                "Comparison with baselines on PartNet's furniture layouts (ShapeAssembly cuboids; the paper's "
                "Table 5 categories)",
                "One model per method and column, trained and tested on PartNet's official splits of the "
                "ShapeAssembly programs (box parts with PartNet's real part layouts).",
            ),
        )
        name = "shapeassembly-comparison" + ("-quick" if quick else "")
        description = "SPAFormer vs the baselines on PartNet chair/table/storage layouts (ShapeAssembly)"
        if quick:
            limit = "--points 256 --limit 1000 --workers 2"
            hint = _SHAPEASSEMBLY_BUILD.format(data=data) + f" {limit}"
            est = ("18 runs x 10 epochs on the ShapeAssembly quick set (1,000 programs per category, 256 "
                   "points per part)")
        else:
            hint = _SHAPEASSEMBLY_BUILD.format(data=data)
            est = "18 runs x 800 epochs on the full PartNet-split ShapeAssembly set: GPU days"
        return Suite(name, description, tables, tuple(runs), quick, est, data=data, data_hint=hint)
    tables = (
        TableSpec(
            "comparison",
            "Comparison with baselines per category (the paper's Tables 5 and 6)",
            "One model per method and column; Daily: one model on the 18 daily-object categories.",
        ),
    )
    name = "paper-comparison" + ("-quick" if quick else "")
    if quick:
        est = (
            "24 runs x 10 epochs; each method's four columns together cover the quickstart set once, "
            "and the six methods together cost about 9 SPAFormer epochs per epoch: about 90 "
            "quickstart-size epochs"
        )
    else:
        est = "24 runs x 800 epochs on PartNet-Assembly: GPU days"
    return Suite(
        name,
        "SPAFormer vs the baselines on Chair, Table, Storage and daily objects (paper Tables 5-6)",
        tables,
        tuple(runs),
        quick,
        est,
    )


def _multitask(quick: bool) -> Suite:
    epochs = ("train.epochs=30",) if quick else ()
    cfg_all = _QUICK if quick else "paper/multitask"
    runs = [
        RunSpec(
            "multitask",
            cfg_all,
            epochs,
            table="multitask",
            row="multitask",
            cells=(("all", "overall"), *((c, c) for c in ALL_CATEGORIES)),
        )
    ]
    for c in ALL_CATEGORIES:
        runs.append(
            RunSpec(
                f"specific-{c.lower()}",
                _QUICK if quick else "paper/base",
                (*epochs, _cats([c])),
                table="multitask",
                row="specific",
                cells=((c, "overall"),),
            )
        )
    tables = (
        TableSpec(
            "multitask",
            "One multi-task model vs one model per category (the paper's Table 4)",
            "multitask: one model trained on all 21 categories, scored per category; specific: "
            "one model per category.",
            metrics=("SCD", "PA", "SR"),
            transpose=True,
        ),
    )
    name = "multitask-vs-specific" + ("-quick" if quick else "")
    if quick:
        est = (
            "1 multitask + 21 specific runs x 30 epochs (the specific runs together cover the set once): "
            "about 60 quickstart-size epochs"
        )
    else:
        est = "22 runs x 800 epochs on PartNet-Assembly: GPU days"
    return Suite(
        name,
        "One model on all categories vs one model per category (paper Table 4)",
        tables,
        tuple(runs),
        quick,
        est,
    )


def builtin_suites() -> dict[str, Suite]:
    """Every built-in suite by name (built afresh on each call: no module state)."""
    suites = [f(q) for f in (_ablations, _comparison, _multitask) for q in (False, True)]
    suites += [_comparison(q, shapeassembly=True) for q in (False, True)]
    return {s.name: s for s in suites}


def get_suite(name: str) -> Suite:
    """The built-in suite ``name``; an unknown name is a KeyError naming the known suites."""
    suites = builtin_suites()
    if name not in suites:
        close = difflib.get_close_matches(name, list(suites), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise KeyError(f"unknown suite {name!r}{hint}; known suites: {', '.join(suites)}")
    return suites[name]


def suite_listing() -> str:
    """One line per built-in suite: name, number of runs, description."""
    lines = []
    for s in builtin_suites().values():
        lines.append(f"{s.name:<31} {len(s.runs):>3} runs  {s.summary}")
    return "\n".join(lines)


# -- running a suite ------------------------------------------------------------------------------
#
# Layout of a suite directory:
#     runs/<run name>/                  the run directory (see spaformer.engine.trainer)
#     runs/<run name>/eval/<split>/     its test report (metrics.md, then metrics.json: the marker
#                                       that the run is finished)
#     report/                           README.md, results.json, PNG charts (write_report)


@dataclass
class RunOutcome:
    """What :func:`run_suite` did with one run: ``status`` is ``skipped`` (already finished),
    ``trained``, ``resumed``, ``evaluated`` (its training had finished) or ``failed``; ``epochs``:
    epochs trained now; ``seconds``: time spent."""

    spec: RunSpec
    status: str
    epochs: int
    seconds: float
    test_pa: float | None = None
    error: str = ""


def run_dir_of(suite_dir: str | os.PathLike, spec: RunSpec) -> Path:
    return Path(suite_dir) / "runs" / spec.name


def report_file_of(run_dir: Path, split: str) -> Path:
    """The evaluation report whose existence marks a run as finished."""
    return run_dir / "eval" / split / "metrics.json"


def _duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


def _last_epoch(run_dir: Path) -> int | None:
    """The 0-based epoch of ``checkpoints/last`` (None when the run has no complete last checkpoint)."""
    meta = run_dir / "checkpoints" / "last" / "checkpoint.json"
    if not meta.is_file():
        return None
    return int(json.loads(meta.read_text())["epoch"])


def evaluate_on_test(cfg: ExperimentConfig, checkpoint: Path, out_dir: Path) -> dict[str, Any]:
    """Score ``checkpoint`` on the test split of the run's data, categories and order; write
    ``metrics.md`` and ``metrics.json`` into ``out_dir`` and return the summary."""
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
    )
    report.meta["checkpoint"] = info
    report.write(out_dir)
    return report.summary


def _train_and_evaluate(
    spec: RunSpec, cfg: ExperimentConfig, run_dir: Path, report: Path, log: Callable[[str], None]
) -> RunOutcome:
    from spaformer.engine.trainer import Trainer

    t0 = time.perf_counter()
    last = _last_epoch(run_dir)
    done = last is not None and last + 1 >= cfg.train.epochs
    status, trained = "trained", cfg.train.epochs
    if last is not None:
        status, trained = ("evaluated", 0) if done else ("resumed", cfg.train.epochs - (last + 1))
    if not done:
        Trainer(cfg, run_dir=run_dir, resume=last is not None, overwrite=last is None, log=log).fit()
    best = run_dir / "checkpoints" / "best"
    checkpoint = best if (best / "checkpoint.json").is_file() else run_dir / "checkpoints" / "last"
    summary = evaluate_on_test(cfg, checkpoint, report.parent)
    return RunOutcome(spec, status, trained, time.perf_counter() - t0, summary["overall"].get("PA"))


def _progress_line(k: int, n: int, o: RunOutcome) -> str:
    pa = "–" if o.test_pa is None else f"{o.test_pa:.1f}"
    head = f"[{k}/{n}] {o.spec.name}: "
    if o.status == "skipped":
        return head + f"finished earlier (skipped), test PA {pa}"
    if o.status == "failed":
        return head + f"FAILED after {_duration(o.seconds)}: {o.error}"
    if o.status == "evaluated":
        return head + f"training had finished, evaluated in {_duration(o.seconds)}, test PA {pa}"
    verb = "resumed, trained" if o.status == "resumed" else "trained"
    epochs = f"{o.epochs} epoch" + ("" if o.epochs == 1 else "s")
    return head + f"{verb} {epochs} in {_duration(o.seconds)}, test PA {pa}"


def run_suite(
    suite: Suite,
    suite_dir: str | os.PathLike,
    *,
    only: Sequence[str] | None = None,
    overrides: Sequence[str] = (),
    log: Callable[[str], None] = print,
    epoch_log: Callable[[str], None] | None = None,
) -> list[RunOutcome]:
    """Run (train + evaluate on the test split) the runs of ``suite`` named in ``only`` (all by
    default) into ``suite_dir/runs/<name>``, printing one line per run.

    Resumable: a run with a test report is skipped; a run with a ``checkpoints/last`` that has not
    reached its last epoch is resumed (exactly, see the trainer); a finished training that was
    not evaluated is only evaluated; anything else is trained from scratch (a partial directory
    is replaced). ``overrides`` (``section.key=value``) apply to every run, e.g. ``data.path=DIR``.
    Every config is checked before anything runs. A run whose training fails (e.g. a NaN loss)
    is reported and the suite goes on. Returns one :class:`RunOutcome` per run.
    """
    from spaformer.engine.trainer import TrainingError

    specs = suite.select(only)
    base = ("train.progress=false", *overrides)
    configs = [run_config(s, (*base, f"train.out_dir={run_dir_of(suite_dir, s)}")) for s in specs]
    outcomes = []
    for k, (spec, cfg) in enumerate(zip(specs, configs, strict=True), 1):
        run_dir = run_dir_of(suite_dir, spec)
        report = report_file_of(run_dir, cfg.data.test_split)
        if report.is_file():
            pa = json.loads(report.read_text())["summary"]["overall"].get("PA")
            outcome = RunOutcome(spec, "skipped", 0, 0.0, pa)
        else:
            t0 = time.perf_counter()
            try:
                outcome = _train_and_evaluate(spec, cfg, run_dir, report, epoch_log or (lambda s: None))
            except TrainingError as e:
                outcome = RunOutcome(spec, "failed", 0, time.perf_counter() - t0, error=str(e))
        log(_progress_line(k, len(specs), outcome))
        outcomes.append(outcome)
    return outcomes


# -- the report ------------------------------------------------------------------------------------
_PARTS_KEYS = ("<=10", ">10")


def _fmt(metric: str, value: Any) -> str:
    if value is None:
        return "–"
    return f"{value:.2f}" if metric == "SCD" else f"{value:.1f}"


def _train_info(run_dir: Path) -> dict[str, Any] | None:
    meta = run_dir / "checkpoints" / "last" / "checkpoint.json"
    if not meta.is_file():
        return None
    m = json.loads(meta.read_text())
    history = m.get("history", [])
    best = m.get("best") or {}
    return {
        "epochs": int(m["epoch"]) + 1,
        "best_epoch": best.get("epoch"),
        "train_seconds": round(sum(float(r.get("epoch_seconds", 0.0)) for r in history), 1),
        "model": m.get("model", {}).get("name"),
    }


def collect_results(suite: Suite, suite_dir: str | os.PathLike) -> dict[str, Any]:
    """Every number of the suite: per run its spec, training facts and test summary (``None`` for
    runs not finished yet), and per table the filled cells ``rows[row][column][metric]``."""
    runs: dict[str, Any] = {}
    for spec in suite.runs:
        run_dir = run_dir_of(suite_dir, spec)
        reports = sorted((run_dir / "eval").glob("*/metrics.json"))
        summary = json.loads(reports[0].read_text())["summary"] if reports else None
        runs[spec.name] = {
            "config": spec.config,
            "overrides": list(spec.overrides),
            "model": dict(spec.model) if spec.model is not None else None,
            "table": spec.table,
            "row": spec.label,
            "flags": dict(spec.flags),
            "finished": summary is not None,
            "train": _train_info(run_dir),
            "test": None
            if summary is None
            else {k: summary[k] for k in ("overall", "per_category", "by_parts")},
        }
    tables: dict[str, Any] = {}
    for t in suite.tables:
        rows: dict[str, dict[str, dict[str, float | None]]] = {}
        columns: list[str] = []
        for spec in suite.runs:
            if spec.table != t.key:
                continue
            row = rows.setdefault(spec.label, {})
            test = runs[spec.name]["test"]
            for column, key in spec.cells:
                if column not in columns:
                    columns.append(column)
                s = (
                    None
                    if test is None
                    else (test["overall"] if key == "overall" else test["per_category"].get(key))
                )
                row[column] = {m: (None if s is None else s.get(m)) for m in t.metrics}
        tables[t.key] = {"title": t.title, "columns": columns, "metrics": list(t.metrics), "rows": rows}
    return {"suite": suite.name, "description": suite.description, "runs": runs, "tables": tables}


def _md_table(header: list[str], body: list[list[str]], centred: int = 0) -> str:
    """A Markdown table: the first column left-aligned, the next ``centred`` centred, the rest right."""
    align = ["---"] + [":---:"] * centred + ["---:"] * (len(header) - 1 - centred)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def _table_markdown(t: TableSpec, data: dict[str, Any], flags: dict[str, dict[str, bool]]) -> str:
    """The table ``t`` laid out like the paper's: a row per method (check marks for its flags), per
    column its metrics; transposed (a row per column label) when ``t.transpose``."""
    rows, columns, metrics = data["rows"], data["columns"], t.metrics
    if t.transpose:
        header = ["category"] + [f"{r} {m}" for r in rows for m in metrics]
        body = [[c] + [_fmt(m, rows[r].get(c, {}).get(m)) for r in rows for m in metrics] for c in columns]
        return _md_table(header, body)
    flag_names = list(dict.fromkeys(k for r in rows for k in flags.get(r, {})))
    cells = [f"{c} {m}" if len(columns) > 1 else m for c in columns for m in metrics]
    body = []
    for r, row in rows.items():
        marks = ["✓" if flags.get(r, {}).get(f) else " " for f in flag_names]
        body.append([r] + marks + [_fmt(m, row.get(c, {}).get(m)) for c in columns for m in metrics])
    return _md_table([t.row_header, *flag_names, *cells], body, centred=len(flag_names))


def _parts_markdown(results: dict[str, Any]) -> str:
    header = ["run"] + [f"{k} {m}" for k in _PARTS_KEYS for m in METRICS]
    body = []
    for name, run in results["runs"].items():
        parts = (run["test"] or {}).get("by_parts", {})
        body.append([name] + [_fmt(m, (parts.get(k) or {}).get(m)) for k in _PARTS_KEYS for m in METRICS])
    return _md_table(header, body)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    tmp = path.with_name(path.stem + ".tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _bar_chart(t: TableSpec, data: dict[str, Any], path: Path) -> Path:
    """One panel per metric (two panels a line); groups of bars: the table's columns, one bar per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows, columns = list(data["rows"]), data["columns"]
    ncols = min(2, len(t.metrics))
    nrows = -(-len(t.metrics) // ncols)
    panel_w = max(4.5, 0.2 * len(columns) * len(rows) + 2.0)
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_w * ncols, 3.2 * nrows), squeeze=False)
    for ax in axes.flat[len(t.metrics) :]:
        ax.set_visible(False)
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(columns))
    for ax, m in zip(axes.flat, t.metrics, strict=False):
        for i, r in enumerate(rows):
            vals = [data["rows"][r].get(c, {}).get(m) for c in columns]
            ax.bar(
                x + (i - (len(rows) - 1) / 2) * width,
                [np.nan if v is None else v for v in vals],
                width,
                label=r,
            )
        tilt = len(columns) > 4
        ax.set_xticks(x, columns, rotation=45 if tilt else 0, ha="right" if tilt else "center", fontsize=8)
        ax.set_ylim(bottom=0)
        ax.set_title(f"{m} ({'x1e3, lower is better' if m == 'SCD' else '%, higher is better'})", fontsize=9)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(t.title, fontsize=10)
    return _save(fig, path)


def _per_category_chart(results: dict[str, Any], path: Path) -> Path | None:
    """A heat map of test PA: one row per finished run, one column per category it was scored on."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = {n: r["test"]["per_category"] for n, r in results["runs"].items() if r["test"]}
    if not runs:
        return None
    cats = sorted({c for pc in runs.values() for c in pc})
    grid = np.array(
        [[(pc.get(c) or {}).get("PA", np.nan) for c in cats] for pc in runs.values()], dtype=float
    )
    fig, ax = plt.subplots(figsize=(4 + 0.45 * len(cats), 1.5 + 0.3 * len(runs)))
    im = ax.imshow(grid, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cats)), cats, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(runs)), list(runs), fontsize=7)
    for (i, j), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=6, color="w" if v < 60 else "k")
    fig.colorbar(im, ax=ax, label="test PA %")
    ax.set_title("test part accuracy per category", fontsize=10)
    return _save(fig, path)


def _parts_chart(results: dict[str, Any], path: Path) -> Path | None:
    """Test PA of every finished run on shapes with <= 10 and > 10 parts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = {n: r["test"]["by_parts"] for n, r in results["runs"].items() if r["test"]}
    if not runs:
        return None
    x = np.arange(len(runs))
    fig, ax = plt.subplots(figsize=(2 + 0.5 * len(runs), 3.8))
    for i, k in enumerate(_PARTS_KEYS):
        vals = [(bp.get(k) or {}).get("PA") for bp in runs.values()]
        ax.bar(x + (i - 0.5) * 0.4, [np.nan if v is None else v for v in vals], 0.4, label=f"{k} parts")
    ax.set_xticks(x, list(runs), rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("test PA %")
    ax.legend(fontsize=8)
    ax.set_title("part accuracy by part count", fontsize=10)
    return _save(fig, path)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def machine_info() -> dict[str, Any]:
    """Where the report was written: OS, CPU count, Python, torch and the GPU if any."""
    import platform

    import torch

    info: dict[str, Any] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
    }
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    return info


def write_report(suite: Suite, suite_dir: str | os.PathLike, command: str = "") -> Path:
    """Write ``suite_dir/report/``: ``results.json`` (every number), ``README.md`` (the paper-style
    tables, the <=10 / >10 parts table, the runs) and PNG charts. Runs not finished show as "–".
    Returns the report directory."""
    out = Path(suite_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    results = collect_results(suite, suite_dir)
    results["command"], results["machine"] = command, machine_info()
    flags = {spec.label: dict(spec.flags) for spec in suite.runs if spec.flags}
    pictures: list[Path] = []
    lines = [f"# Benchmark `{suite.name}`", "", suite.summary + ".", ""]
    if suite.estimate:
        lines += [f"Expected cost (an estimate, not a measurement): {suite.estimate}.", ""]
    if command:
        lines += ["Produced by:", "", "```", command, "```", ""]
    lines += ["Report written on: " + ", ".join(f"{k} {v}" for k, v in results["machine"].items()) + ".", ""]
    done = sum(r["finished"] for r in results["runs"].values())
    lines += [
        f"{done} of {len(suite.runs)} runs finished. Metrics on the test split: SCD x1e3 (lower is "
        f"better), PA, CA, SR in % (higher is better); see docs/metrics.md.",
        "",
    ]
    for t in suite.tables:
        data = results["tables"][t.key]
        lines += [f"## {t.title}", ""]
        if t.caption:
            lines += [t.caption, ""]
        lines += [_table_markdown(t, data, flags), ""]
        pic = _bar_chart(t, data, out / f"{t.key}.png")
        pictures.append(pic)
        lines += [f"![{t.title}]({pic.name})", ""]
    lines += ["## By part count (<= 10 / > 10 parts)", "", _parts_markdown(results), ""]
    for pic in (
        _parts_chart(results, out / "parts.png"),
        _per_category_chart(results, out / "per_category.png"),
    ):
        if pic is not None:
            pictures.append(pic)
            lines += [f"![{pic.stem}]({pic.name})", ""]
    lines += [
        "## Runs",
        "",
        _md_table(
            ["run", "config", "model", "epochs", "best epoch", "train time", "finished"],
            [
                [
                    n,
                    r["config"],
                    (r["train"] or {}).get("model") or "–",
                    str((r["train"] or {}).get("epochs", "–")),
                    str((r["train"] or {}).get("best_epoch", "–")),
                    _duration(r["train"]["train_seconds"]) if r["train"] else "–",
                    "yes" if r["finished"] else "no",
                ]
                for n, r in results["runs"].items()
            ],
        ),
        "",
    ]
    _write_atomic(out / "results.json", (json.dumps(results, indent=1) + "\n").encode())
    _write_atomic(out / "README.md", "\n".join(lines).encode())
    return out
