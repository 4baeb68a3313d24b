"""Benchmark suites as data: a suite is a YAML file (built-in ones in ``configs/suites/``).

A suite names its dataset, one **budget** (optimizer updates, batch size, validation interval,
learning-rate decay in updates, seeds) and one **part encoder** (PointNet widths, feature size)
that every run gets, and its report tables. A table is a grid: its ``columns`` (usually category
groups, each with its ``data.categories`` and overrides) times its ``rows`` (methods or variants,
each with its config, ``model`` section, overrides or check-mark flags). Every (row, column) cell
is one run named by the table's ``run_name`` pattern, unless the row is ``one_run: true`` (one run
scored on every column, e.g. the multitask model) or ``skip``s the column. Each run is trained once
per seed. docs/benchmarks.md describes the format; ``spaformer benchmark --list`` lists the suites.

How the budget becomes a run config: one trainer epoch is ``val_every`` updates (``data.epoch_shapes
= batch_size * val_every`` shapes, drawn so that every training shape is seen once before any is
seen twice, see :mod:`spaformer.data.mixture`), ``train.epochs = updates / val_every``, validation
after every such epoch, ``optim.decay_every = lr_decay_every / val_every``. So every run of a suite
makes the same number of optimizer updates with the same learning-rate schedule whatever its
training set's size. The keys the budget and the encoder set (:data:`RESERVED`) may not be
overridden anywhere else: change ``budget.*`` / ``encoder.*`` instead (also on the command line).
"""

from __future__ import annotations

import dataclasses
import difflib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spaformer.engine.config import (
    BUILTIN_CONFIG_DIR,
    ConfigError,
    ExperimentConfig,
    config_from_dict,
    merge,
    parse_overrides,
    read_config_file,
)

METRICS = ("SCD", "PA", "CA", "SR")
NEVER = 10**9  # optim.decay_every (trainer epochs) of a budget without learning-rate decay
SUITE_DIR = BUILTIN_CONFIG_DIR / "suites"

# The config keys the budget and the encoder set, and what to change instead.
RESERVED = {
    "train.epochs": "budget.updates",
    "train.batch_size": "budget.batch_size",
    "train.val_every": "budget.val_every",
    "train.seed": "budget.seeds",
    "data.epoch_shapes": "budget.val_every",
    "data.max_train_shapes": "budget.updates",
    "optim.decay_every": "budget.lr_decay_every",
    "model.pointnet_widths": "encoder.pointnet_widths",
    "model.feature_dim": "encoder.feature_dim",
}


def _check_not_reserved(overrides: Sequence[str], where: str) -> None:
    for item in overrides:
        key = item.partition("=")[0].strip()
        if key in RESERVED:
            raise ConfigError(f"{where}: {key} is set by the suite's budget or encoder; change "
                              f"{RESERVED[key]} instead")


@dataclass(frozen=True)
class Budget:
    """What every run of a suite gets: ``updates`` optimizer updates at ``batch_size``, validated
    (whole validation split) every ``val_every`` updates, the learning rate multiplied by the
    config's ``optim.decay_factor`` every ``lr_decay_every`` updates (None: never), once per seed."""

    updates: int
    batch_size: int
    val_every: int
    seeds: tuple[int, ...] = (0,)
    lr_decay_every: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", tuple(self.seeds))
        for key in ("updates", "batch_size", "val_every"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"budget.{key} must be an integer >= 1, got {v!r}")
        if self.updates % self.val_every:
            raise ConfigError(f"budget.updates ({self.updates}) must be a multiple of budget.val_every "
                              f"({self.val_every})")
        d = self.lr_decay_every
        if d is not None and (isinstance(d, bool) or not isinstance(d, int) or d < 1 or d % self.val_every):
            raise ConfigError(f"budget.lr_decay_every must be null or a positive multiple of budget.val_every "
                              f"({self.val_every}), got {d!r}")
        if not self.seeds or any(isinstance(s, bool) or not isinstance(s, int) for s in self.seeds):
            raise ConfigError(f"budget.seeds must be a non-empty list of integers, got {list(self.seeds)}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"budget.seeds lists a seed twice: {list(self.seeds)}")

    @property
    def epochs(self) -> int:
        """Trainer epochs: ``val_every`` updates each."""
        return self.updates // self.val_every

    def overrides(self, seed: int) -> tuple[str, ...]:
        """The config overrides of one run with ``seed``."""
        out = [f"train.epochs={self.epochs}", f"train.batch_size={self.batch_size}", "train.val_every=1",
               f"data.epoch_shapes={self.batch_size * self.val_every}", "data.max_train_shapes=null",
               f"train.seed={seed}"]
        # no decay: a step longer than any run (a constant, so that a longer budget can still resume)
        decay = self.lr_decay_every // self.val_every if self.lr_decay_every else NEVER
        out.append(f"optim.decay_every={decay}")
        return tuple(out)

    def describe(self) -> str:
        decay = f", learning rate decayed every {self.lr_decay_every:,} updates" if self.lr_decay_every else ""
        seeds = ", ".join(map(str, self.seeds))
        return (f"{self.updates:,} optimizer updates at batch {self.batch_size} "
                f"({self.updates * self.batch_size:,} training shapes drawn), validation every {self.val_every:,} "
                f"updates{decay}; seeds {seeds}")


@dataclass(frozen=True)
class Encoder:
    """The PointNet part encoder every model of a suite uses: layer widths and feature size."""

    pointnet_widths: tuple[int, ...]
    feature_dim: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "pointnet_widths", tuple(self.pointnet_widths))
        ws = self.pointnet_widths
        if not ws or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in ws):
            raise ConfigError(f"encoder.pointnet_widths must be positive integers, got {list(ws)}")
        if isinstance(self.feature_dim, bool) or not isinstance(self.feature_dim, int) or self.feature_dim < 1:
            raise ConfigError(f"encoder.feature_dim must be an integer >= 1, got {self.feature_dim!r}")

    def overrides(self) -> tuple[str, ...]:
        return (f"model.pointnet_widths=[{','.join(map(str, self.pointnet_widths))}]",
                f"model.feature_dim={self.feature_dim}")

    def describe(self) -> str:
        return f"PointNet {'-'.join(map(str, self.pointnet_widths))}, feature {self.feature_dim}"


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
    """One experiment of a suite (trained once per seed of the suite's budget).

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
    """A named list of runs, the tables they fill, and the budget and encoder they all share.

    data: the dataset of every run when --data is not given: "" (each config's data.path, or for a
    quick suite the synthetic quickstart set, built if missing) or a directory that must exist;
    data_hint: how to build it when it is missing.
    """

    name: str
    description: str
    tables: tuple[TableSpec, ...]
    runs: tuple[RunSpec, ...]
    budget: Budget
    encoder: Encoder
    quick: bool = False
    estimate: str = ""
    data: str = ""
    data_hint: str = ""
    source: str = ""

    @property
    def summary(self) -> str:
        """The one-line description, marking a quick CPU variant."""
        where = f"{self.data}" if self.data else "synthetic set"
        quick = f" [quick CPU variant: {where}]" if self.quick else ""
        return self.description + quick

    def __post_init__(self) -> None:
        names = [r.name for r in self.runs]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"suite {self.name!r}: run names used twice: {', '.join(dupes)}")
        keys = {t.key for t in self.tables}
        for r in self.runs:
            if r.table not in keys:
                raise ConfigError(f"suite {self.name!r}: run {r.name!r} names table {r.table!r}, which the "
                                  f"suite does not define ({', '.join(sorted(keys))})")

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

    def run_config(self, spec: RunSpec, seed: int | None = None, extra: Sequence[str] = ()) -> ExperimentConfig:
        """The validated config of ``spec`` with ``seed`` (default: the budget's first): its config,
        model section and overrides, then the encoder and the budget, then ``extra`` (e.g. the data
        path and run directory; reserved keys are refused). Errors name the run."""
        seed = self.budget.seeds[0] if seed is None else seed
        try:
            _check_not_reserved(spec.overrides, f"run {spec.name!r}")
            _check_not_reserved(extra, "overrides")
            raw = read_config_file(spec.config)
            if spec.model is not None:
                raw["model"] = dict(spec.model)
            updates = [*spec.overrides, *self.encoder.overrides(), *self.budget.overrides(seed), *extra]
            return config_from_dict(merge(raw, parse_overrides(updates)))
        except ConfigError as e:
            raise ConfigError(f"run {spec.name!r} ({spec.config}): {e}") from e

    def with_overrides(self, overrides: Sequence[str]) -> Suite:
        """This suite with ``budget.KEY=VALUE`` / ``encoder.KEY=VALUE`` overrides applied."""
        if not overrides:
            return self
        tree = parse_overrides(overrides)
        changes: dict[str, Any] = {}
        for section, cls in (("budget", Budget), ("encoder", Encoder)):
            if section in tree:
                current = dataclasses.asdict(getattr(self, section))
                changes[section] = _build(cls, merge(current, tree.pop(section)), section, "override")
        if tree:
            raise ConfigError(f"suite override {', '.join(tree)}: only budget.* and encoder.* change a suite")
        return dataclasses.replace(self, **changes)


def run_dir_of(suite_dir: str | os.PathLike, spec: RunSpec, seed: int) -> Path:
    """The run directory of one seed of ``spec`` in a suite directory."""
    return Path(suite_dir) / "runs" / spec.name / f"seed-{seed}"


def report_file_of(run_dir: Path, split: str = "test") -> Path:
    """The evaluation report whose existence marks a run as finished."""
    return run_dir / "eval" / split / "metrics.json"


def split_overrides(overrides: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(suite overrides, run overrides)``: ``budget.*`` / ``encoder.*`` change the suite, the rest
    (``section.key=value``) every run's config."""
    suite = [o for o in overrides if o.split("=", 1)[0].strip().split(".")[0] in ("budget", "encoder")]
    return suite, [o for o in overrides if o not in suite]


# -- reading suite files ------------------------------------------------------------------------
_SUITE_KEYS = {"base", "description", "quick", "estimate", "data", "data_hint", "config", "overrides", "budget",
               "encoder", "tables"}
_TABLE_KEYS = {"key", "title", "caption", "metrics", "transpose", "row_header", "run_name", "flags", "columns",
               "rows"}
_COLUMN_KEYS = {"label", "slug", "categories", "overrides"}
_ROW_KEYS = {"label", "slug", "config", "model", "overrides", "flags", "one_run", "skip"}


def _check_keys(node: Any, known: set[str], where: str) -> dict[str, Any]:
    if not isinstance(node, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {node!r}")
    for key in node:
        if key not in known:
            close = difflib.get_close_matches(str(key), sorted(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{where}: unknown key {key!r}{hint}")
    return dict(node)


def _build(cls: type, values: Any, section: str, where: str) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    values = _check_keys(values, names, f"{where}: {section}")
    required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
    missing = [k for k in required if k not in values]
    if missing:
        raise ConfigError(f"{where}: {section} needs {', '.join(missing)}")
    try:
        return cls(**values)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


def _strings(node: Any, where: str) -> tuple[str, ...]:
    if node is None:
        return ()
    if not isinstance(node, list) or not all(isinstance(x, str) for x in node):
        raise ConfigError(f"{where}: expected a list of strings, got {node!r}")
    return tuple(node)


def _slug(node: Mapping[str, Any], where: str) -> str:
    label = node.get("label")
    if not isinstance(label, str) or not label:
        raise ConfigError(f"{where}: needs a label (a string)")
    return str(node.get("slug") or label.lower())


def _table_runs(t: Mapping[str, Any], suite_config: str, suite_overrides: tuple[str, ...],
                where: str) -> list[RunSpec]:
    """The runs of one table: its rows times its columns (module docstring)."""
    key = t["key"]
    columns = t.get("columns") or [{"label": "all"}]
    rows = t.get("rows")
    if not isinstance(columns, list) or not isinstance(rows, list) or not rows:
        raise ConfigError(f"{where}: columns and rows must be lists (rows not empty)")
    flag_keys = _check_keys(t.get("flags") or {}, set(t.get("flags") or {}), f"{where}: flags")
    for name, target in flag_keys.items():
        if not isinstance(target, str):
            raise ConfigError(f"{where}: flags.{name} must name the config key it switches, got {target!r}")
    pattern = str(t.get("run_name", "{row}-{column}"))
    runs = []
    for j, col in enumerate(columns):
        _check_keys(col, _COLUMN_KEYS, f"{where}: columns[{j}]")
    labels = [str(c["label"]) for c in columns]
    for i, row in enumerate(rows):
        rw = f"{where}: rows[{i}]"
        row = _check_keys(row, _ROW_KEYS, rw)
        skip = _strings(row.get("skip"), f"{rw}: skip")
        for s in skip:
            if s not in labels:
                raise ConfigError(f"{rw}: skip names column {s!r}, which the table does not have ({', '.join(labels)})")
        flags = _check_keys(row.get("flags") or {}, set(flag_keys), f"{rw}: flags")
        if any(not isinstance(v, bool) for v in flags.values()):
            raise ConfigError(f"{rw}: flags must be true or false, got {flags}")
        flag_ov = tuple(f"{flag_keys[k]}={str(v).lower()}" for k, v in flags.items())
        row_ov = (*flag_ov, *_strings(row.get("overrides"), f"{rw}: overrides"))
        _check_not_reserved(row_ov, rw)
        common = dict(config=str(row.get("config") or suite_config), model=row.get("model"), table=key,
                      row=str(row.get("label") or ""), flags=tuple((k, bool(v)) for k, v in flags.items()))
        if row.get("model") is not None:
            model = _check_keys(row["model"], set(row["model"]), f"{rw}: model")
            for k in ("pointnet_widths", "feature_dim"):
                if k in model:
                    raise ConfigError(f"{rw}: model.{k} is set by the suite's encoder; change encoder.{k} instead")
        used = [c for c in columns if str(c["label"]) not in skip]
        if row.get("one_run"):
            cells = []
            for c in used:
                cats = c.get("categories")
                if cats is not None and len(cats) != 1:
                    raise ConfigError(f"{rw}: a one_run row is scored per column, so column {c['label']!r} "
                                      f"must name one category (or none: the whole test split)")
                cells.append((str(c["label"]), "overall" if cats is None else str(cats[0])))
            runs.append(RunSpec(_slug(row, rw), overrides=(*suite_overrides, *row_ov), cells=tuple(cells), **common))
            continue
        for c in used:
            cw = f"{where}: column {c['label']!r}"
            cats = c.get("categories")
            cat_ov = () if cats is None else (f"data.categories=[{','.join(_strings(cats, f'{cw}: categories'))}]",)
            try:
                name = pattern.format(row=_slug(row, rw), column=_slug(c, cw))
            except (KeyError, IndexError) as e:
                raise ConfigError(f"{where}: run_name {pattern!r} may use only {{row}} and {{column}}, "
                                  f"not {e}") from None
            col_ov = (*cat_ov, *_strings(c.get("overrides"), f"{cw}: overrides"))
            _check_not_reserved(col_ov, cw)
            ov = (*suite_overrides, *col_ov, *row_ov)
            runs.append(RunSpec(name, overrides=ov, cells=((str(c["label"]), "overall"),), **common))
    return runs


def _shown(path: Path) -> str:
    """A suite file as a report names it: a built-in one relative to the package's parent."""
    try:
        return str(path.resolve().relative_to(BUILTIN_CONFIG_DIR.parent.parent))
    except ValueError:
        return str(path)


def load_suite(path: str | os.PathLike) -> Suite:
    """The suite of a YAML file (named by the file's stem); errors name the file and the key."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"suite file {p} does not exist")
    raw = read_config_file(p)  # with its ``base:`` chain: mappings merged key by key, lists replaced
    where = str(p)
    try:
        _check_keys(raw, _SUITE_KEYS, where)
        for key in ("description", "budget", "encoder", "tables"):
            if key not in raw:
                raise ConfigError(f"{where}: a suite needs {key!r}")
        overrides = _strings(raw.get("overrides"), f"{where}: overrides")
        _check_not_reserved(overrides, f"{where}: overrides")
        config = str(raw.get("config") or "quickstart")
        if not isinstance(raw["tables"], list) or not raw["tables"]:
            raise ConfigError(f"{where}: tables must be a non-empty list")
        tables, runs = [], []
        for k, t in enumerate(raw["tables"]):
            tw = f"{where}: tables[{k}]"
            t = _check_keys(t, _TABLE_KEYS, tw)
            if "key" not in t or "title" not in t:
                raise ConfigError(f"{tw}: needs key and title")
            metrics = tuple(t.get("metrics") or METRICS)
            unknown = [m for m in metrics if m not in METRICS]
            if unknown:
                raise ConfigError(f"{tw}: unknown metrics {unknown} (known: {', '.join(METRICS)})")
            tables.append(TableSpec(str(t["key"]), str(t["title"]), str(t.get("caption") or ""), metrics,
                                    bool(t.get("transpose", False)), str(t.get("row_header") or "method")))
            runs += _table_runs(t, config, overrides, f"{tw} ({t['key']})")
        return Suite(p.stem, str(raw["description"]), tuple(tables), tuple(runs),
                     _build(Budget, raw["budget"], "budget", where), _build(Encoder, raw["encoder"], "encoder", where),
                     bool(raw.get("quick", False)), " ".join(str(raw.get("estimate") or "").split()),
                     str(raw.get("data") or ""), " ".join(str(raw.get("data_hint") or "").split()), _shown(p))
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def builtin_suite_files() -> dict[str, Path]:
    return {f.stem: f for f in sorted(SUITE_DIR.glob("*.yaml"))}


def builtin_suites() -> dict[str, Suite]:
    """Every built-in suite by name (read afresh on each call: no module state)."""
    return {name: load_suite(f) for name, f in builtin_suite_files().items()}


def get_suite(name: str) -> Suite:
    """A built-in suite by name, or the suite file at path ``name``; otherwise a KeyError naming the
    known suites."""
    files = builtin_suite_files()
    if name in files:
        return load_suite(files[name])
    if name.endswith((".yaml", ".yml")) and Path(name).is_file():
        return load_suite(name)
    close = difflib.get_close_matches(name, list(files), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise KeyError(f"unknown suite {name!r}{hint} (not a built-in suite nor a suite .yaml file); "
                   f"known suites: {', '.join(files)}")


def suite_listing() -> str:
    """One line per built-in suite: name, number of runs and seeds, description."""
    lines = []
    for s in builtin_suites().values():
        lines.append(f"{s.name:<31} {len(s.runs):>3} runs x {len(s.budget.seeds)} seeds  {s.summary}")
    return "\n".join(lines)


__all__ = ["METRICS", "RESERVED", "Budget", "Encoder", "RunSpec", "Suite", "TableSpec", "builtin_suites",
           "get_suite", "load_suite", "report_file_of", "run_dir_of", "split_overrides", "suite_listing"]
