"""A folder of ShapeAssembly programs -> a packed dataset of cuboid-part assemblies, with a report.

Layout read (the ShapeAssembly repository's ``code/``, see ``docs/shapeassembly.md``)::

    PROGRAMS_DIR/{chair,table,storage}/<anno_id>.txt      the programs
    SPLITS_DIR/{chair,table,storage}/{train,val}.txt       ShapeAssembly's splits (anno_ids)
    STATS_DIR/{Chair,Table,StorageFurniture}.{train,val,test}.json   PartNet's official splits

Every program is parsed and executed; its leaf cuboids become box meshes, sampled (seeded by the
category and anno_id, see :mod:`.meshes`) and turned into a record by
:func:`spaformer.data.record.build_assembly`. Programs are dropped, with the reason in
``report.json``, for an execution error, a degenerate cuboid, more than ``max_parts`` parts, no
split, or a record that cannot be built. The shape id is the PartNet anno_id. The output is the
same bytes for the same inputs and parameters, whatever the number of workers.
"""

from __future__ import annotations

import json
import os
import shutil
import zlib
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from spaformer import safety
from spaformer.data.importers.shapeassembly.interpreter import execute_program
from spaformer.data.importers.shapeassembly.meshes import degenerate_reason, sample_box_points
from spaformer.data.importers.shapeassembly.parser import ShapeAssemblyError, read_program
from spaformer.data.record import (
    DEFAULT_MAX_PARTS,
    Assembly,
    BuildConfig,
    InvalidAssemblyError,
    build_assembly,
)
from spaformer.data.store import commit_output_dir, prepare_output_dir, write_dataset
from spaformer.geometry.frames import DegenerateGeometryError

# Program folder name -> PartNet category name.
CATEGORIES = {"chair": "Chair", "table": "Table", "storage": "StorageFurniture"}
REPORT_NAME = "report.json"

EXECUTION_ERROR = "execution error"
DEGENERATE = "degenerate cuboid"
TOO_MANY_PARTS = "too many parts"
NO_SPLIT = "no split"
BUILD_ERROR = "build error"
REASONS = (EXECUTION_ERROR, DEGENERATE, TOO_MANY_PARTS, NO_SPLIT, BUILD_ERROR)


@dataclass(frozen=True)
class ImportConfig:
    """Parameters of :func:`import_shapeassembly`.

    categories: program folder names (chair, table, storage); limit: at most this many programs
    per category (the first by anno_id among those in a split), None for all; bevel: edge chamfer
    width in the programs' units (0: plain boxes); workers: processes (1: in this process).
    """

    categories: tuple[str, ...] = tuple(CATEGORIES)
    n_points: int = 1000
    max_parts: int = DEFAULT_MAX_PARTS
    bevel: float = 0.0
    limit: int | None = None
    workers: int = 1

    def __post_init__(self) -> None:
        unknown = [c for c in self.categories if c not in CATEGORIES]
        if unknown or not self.categories:
            raise ValueError(f"unknown ShapeAssembly categories {unknown or list(self.categories)} "
                             f"(known: {', '.join(CATEGORIES)})")
        if self.bevel < 0:
            raise ValueError(f"bevel must be >= 0, got {self.bevel}")
        if self.limit is not None and self.limit < 1:
            raise ValueError(f"limit must be >= 1, got {self.limit}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        BuildConfig(n_points=self.n_points, max_parts=self.max_parts)


@dataclass(frozen=True)
class ProgramRef:
    """One program file: its folder (chair/table/storage), PartNet anno_id and path."""

    folder: str
    anno_id: str
    path: str

    @property
    def category(self) -> str:
        return CATEGORIES[self.folder]

    @property
    def seed(self) -> int:
        return zlib.crc32(f"{self.folder}/{self.anno_id}".encode())


@dataclass(frozen=True)
class Outcome:
    """The result for one program: ``assembly`` when imported, else ``reason`` and ``detail``.

    parts: its number of leaf cuboids (None when it did not execute).
    """

    ref: ProgramRef
    parts: int | None
    assembly: Assembly | None = None
    reason: str | None = None
    detail: str = ""


@dataclass
class ImportResult:
    """What :func:`import_shapeassembly` did: the dataset path (None if nothing was written) and report."""

    out_dir: Path | None
    report: dict[str, Any] = field(default_factory=dict)


def _id_key(anno_id: str) -> tuple[int, int | str]:
    return (0, int(anno_id)) if anno_id.isdigit() else (1, anno_id)


def find_programs(programs_dir: str | os.PathLike, categories: Sequence[str]) -> list[ProgramRef]:
    """Program files of ``categories`` in ``programs_dir``, by category then anno_id (numeric order)."""
    root = Path(programs_dir)
    if (problem := safety.not_a_dir(root, "ShapeAssembly programs directory")) is not None:
        raise FileNotFoundError(problem)
    missing = [c for c in categories if not (root / c).is_dir()]
    if missing:
        hint = f" (did you mean {root / 'code' / 'data'}?)" if (root / "code" / "data").is_dir() else ""
        raise FileNotFoundError(f"{root}: no program folder {', '.join(missing)}; expected "
                                f"{'/, '.join(categories)}/ with <anno_id>.txt files{hint}")
    refs: list[ProgramRef] = []
    seen: dict[str, str] = {}
    for folder in categories:
        files = sorted((p for p in (root / folder).glob("*.txt") if p.is_file()),
                       key=lambda p: _id_key(p.stem))
        if not files:
            raise FileNotFoundError(f"{root / folder}: no <anno_id>.txt program files")
        for p in files:
            if p.stem in seen:
                raise ValueError(f"anno_id {p.stem} has programs in both {seen[p.stem]}/ and {folder}/")
            seen[p.stem] = folder
            refs.append(ProgramRef(folder, p.stem, str(p)))
    return refs


SplitMap = dict[tuple[str, str], str]


def load_shapeassembly_splits(splits_dir: str | os.PathLike, categories: Sequence[str]) -> SplitMap:
    """(folder, anno_id) -> split name from ``SPLITS_DIR/<folder>/{train,val}.txt``."""
    root = Path(splits_dir)
    out: SplitMap = {}
    for folder in categories:
        for split in ("train", "val"):
            path = root / folder / f"{split}.txt"
            if (problem := safety.not_a_file(path, "ShapeAssembly split list")) is not None:
                raise FileNotFoundError(problem)
            for line_no, line in enumerate(path.read_text().splitlines(), 1):
                anno = line.strip()
                if not anno:
                    continue
                prev = out.setdefault((folder, anno), split)
                if prev != split:
                    raise ValueError(f"{path}:{line_no}: anno_id {anno} is in both {prev} and {split}")
    return out


def _partnet_split_dir(stats_dir: Path) -> Path:
    sub = stats_dir / "train_val_test_split"
    return sub if sub.is_dir() else stats_dir


def load_partnet_splits(stats_dir: str | os.PathLike, categories: Sequence[str]) -> SplitMap:
    """(folder, anno_id) -> split from PartNet's ``<Category>.{train,val,test}.json`` lists.

    ``stats_dir`` is PartNet's ``stats/`` folder or its ``train_val_test_split/`` subfolder.
    """
    root = _partnet_split_dir(Path(stats_dir))
    out: SplitMap = {}
    for folder in categories:
        for split in ("train", "val", "test"):
            path = root / f"{CATEGORIES[folder]}.{split}.json"
            if (problem := safety.not_a_file(path, "PartNet split list")) is not None:
                raise FileNotFoundError(problem)
            try:
                entries = json.loads(path.read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}: not valid JSON ({e})") from e
            if not isinstance(entries, list):
                raise ValueError(f"{path}: expected a list of {{'anno_id': ...}} entries")
            for k, entry in enumerate(entries):
                if not isinstance(entry, dict) or "anno_id" not in entry:
                    raise ValueError(f"{path}: entry {k} has no 'anno_id'")
                anno = str(entry["anno_id"])
                prev = out.setdefault((folder, anno), split)
                if prev != split:
                    raise ValueError(f"{path}: anno_id {anno} is in both {prev} and {split}")
    return out


def select_programs(refs: Sequence[ProgramRef], split_of: SplitMap, limit: int | None
                    ) -> tuple[list[ProgramRef], list[ProgramRef]]:
    """(programs to import, programs in no split): the first ``limit`` per category among those with
    a split (all when None), and every program without one (these are reported, not executed)."""
    chosen: list[ProgramRef] = []
    no_split: list[ProgramRef] = []
    per_folder: Counter[str] = Counter()
    for r in refs:
        if (r.folder, r.anno_id) not in split_of:
            no_split.append(r)
        elif limit is None or per_folder[r.folder] < limit:
            per_folder[r.folder] += 1
            chosen.append(r)
    return chosen, no_split


def convert_program(ref: ProgramRef, config: ImportConfig) -> Outcome:
    """Execute one program and build its record, or say why it is dropped (see module docstring)."""
    try:
        leaves = execute_program(read_program(ref.path))
    except ShapeAssemblyError as e:
        return Outcome(ref, None, reason=EXECUTION_ERROR, detail=str(e))
    n = len(leaves)
    if n == 0:
        return Outcome(ref, 0, reason=EXECUTION_ERROR, detail=f"{ref.path}: the program has no leaf cuboids")
    for leaf in leaves:
        why = degenerate_reason(leaf.box)
        if why is not None:
            return Outcome(ref, n, reason=DEGENERATE, detail=f"{ref.path}:{leaf.line}: {leaf.path}: {why}")
    if n > config.max_parts:
        return Outcome(ref, n, reason=TOO_MANY_PARTS, detail=f"{n} parts > {config.max_parts}")
    try:
        points = [sample_box_points(leaf.box, config.n_points, ref.seed, config.bevel,
                                    f"{ref.path} {leaf.path}") for leaf in leaves]
        asm = build_assembly(points, shape_id=ref.anno_id, category=ref.category,
                             part_names=[leaf.path for leaf in leaves],
                             config=BuildConfig(n_points=config.n_points, max_parts=config.max_parts))
    except (InvalidAssemblyError, DegenerateGeometryError) as e:
        return Outcome(ref, n, reason=BUILD_ERROR, detail=str(e))
    return Outcome(ref, n, assembly=asm)


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)


def _convert_star(args: tuple[ProgramRef, ImportConfig]) -> Outcome:
    return convert_program(*args)


def convert_all(refs: Sequence[ProgramRef], config: ImportConfig,
                on_done: Callable[[Outcome], None] | None = None) -> Iterator[Outcome]:
    """Outcomes of ``refs`` in their order, over ``config.workers`` processes (spawned)."""
    jobs = [(r, config) for r in refs]
    with ExitStack() as stack:
        if config.workers == 1:
            results: Iterator[Outcome] = map(_convert_star, jobs)
        else:
            pool = stack.enter_context(ProcessPoolExecutor(
                max_workers=config.workers, mp_context=get_context("spawn"), initializer=_worker_init))
            results = pool.map(_convert_star, jobs, chunksize=8)
        for out in results:
            if on_done:
                on_done(out)
            yield out


def _histogram(counts: Sequence[int]) -> dict[str, int]:
    c = Counter(counts)
    return {str(k): c[k] for k in sorted(c)}


def build_report(outcomes: Sequence[Outcome], config: ImportConfig, splits: dict[str, list[str]],
                 split_source: str) -> dict[str, Any]:
    """The import report (a JSON-able dict, deterministic): counts, histograms, dropped programs.

    ``splits``: split name -> imported shape ids (anno_ids).
    """
    def summary(outs: Sequence[Outcome]) -> dict[str, Any]:
        executed = [o.parts for o in outs if o.parts is not None]
        imported = [o.assembly.num_parts for o in outs if o.assembly is not None]
        reasons = Counter(o.reason for o in outs if o.reason)
        return {
            "programs": len(outs),
            "executed": len(executed),
            "imported": len(imported),
            "dropped": {r: reasons[r] for r in REASONS if reasons[r]},
            "parts_executed": sum(executed),
            "parts_imported": sum(imported),
            "within_max_parts": sum(1 for n in executed if n <= config.max_parts),
            "over_10_parts_executed": sum(1 for n in executed if n > 10),
            "over_10_parts_imported": sum(1 for n in imported if n > 10),
            "part_histogram_executed": _histogram(executed),
            "part_histogram_imported": _histogram(imported),
        }
    per_cat = {CATEGORIES[f]: summary([o for o in outcomes if o.ref.folder == f]) for f in config.categories}
    dropped = [{"category": o.ref.category, "anno_id": o.ref.anno_id, "reason": o.reason, "parts": o.parts,
                "detail": o.detail} for o in outcomes if o.reason]
    parts_of = {o.assembly.shape_id: o.assembly.num_parts for o in outcomes if o.assembly is not None}
    split_stats = {}
    for name, ids in splits.items():
        counts = [parts_of[i] for i in ids]
        split_stats[name] = {"shapes": len(counts), "parts": sum(counts),
                             "part_histogram": _histogram(counts),
                             "over_10_parts": sum(1 for n in counts if n > 10)}
    return {
        "config": _config_json(config),
        "split_source": split_source,
        "splits": {k: len(v) for k, v in splits.items()},
        "split_stats": split_stats,
        "total": summary(outcomes),
        "categories": per_cat,
        "dropped_programs": dropped,
    }


def _config_json(config: ImportConfig) -> dict[str, Any]:
    """The parameters that shape the output (not ``workers``), JSON-native."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items() if k != "workers"}


def _write_json(path: Path, obj: Any) -> None:
    with open(path, "w") as f:
        f.write(json.dumps(obj, indent=1, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def import_shapeassembly(
    programs_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    config: ImportConfig = ImportConfig(),
    splits_dir: str | os.PathLike | None = None,
    partnet_splits: str | os.PathLike | None = None,
    overwrite: bool = False,
    on_done: Callable[[Outcome], None] | None = None,
    total_hint: Callable[[int], None] | None = None,
) -> ImportResult:
    """Import every program of ``config.categories`` into a dataset at ``out_dir`` with ``report.json``.

    Splits come from ``partnet_splits`` (PartNet's stats folder; train/val/test by anno_id) or
    else ``splits_dir`` (ShapeAssembly's ``data_splits``; train/val). ``report.json`` is written
    into the dataset before it is renamed into place, so the dataset and its report appear
    together. ``on_done`` is called per program (progress), ``total_hint`` once with the count.
    """
    if (splits_dir is None) == (partnet_splits is None):
        raise ValueError("give exactly one of splits_dir (ShapeAssembly splits) and partnet_splits "
                         "(PartNet's official splits)")
    out, tmp = prepare_output_dir(out_dir, overwrite)
    found = find_programs(programs_dir, config.categories)
    if partnet_splits is not None:
        split_of, split_source = load_partnet_splits(partnet_splits, config.categories), "partnet"
        names = ("train", "val", "test")
    else:
        split_of, split_source = load_shapeassembly_splits(splits_dir, config.categories), "shapeassembly"
        names = ("train", "val")
    refs, no_split = select_programs(found, split_of, config.limit)
    if total_hint:
        total_hint(len(refs))
    outcomes = list(convert_all(refs, config, on_done))
    outcomes += [Outcome(r, None, reason=NO_SPLIT, detail=f"anno_id in no {split_source} split list of "
                                                          f"{r.category}") for r in no_split]
    outcomes.sort(key=lambda o: (config.categories.index(o.ref.folder), _id_key(o.ref.anno_id)))
    assemblies = [o.assembly for o in outcomes if o.assembly is not None]
    splits: dict[str, list[str]] = {n: [] for n in names}
    for o in outcomes:
        if o.assembly is not None:
            splits[split_of[(o.ref.folder, o.ref.anno_id)]].append(o.assembly.shape_id)
    report = build_report(outcomes, config, splits, split_source)
    if not assemblies:
        return ImportResult(None, report)
    source = {
        "importer": "shapeassembly",
        "programs_dir": str(programs_dir),
        "split_source": split_source,
        "config": report["config"],
        "dropped": report["total"]["dropped"],
        "report": REPORT_NAME,
    }
    try:
        write_dataset(tmp, assemblies, splits, source=source)
        _write_json(tmp / REPORT_NAME, report)
        commit_output_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ImportResult(out, report)
