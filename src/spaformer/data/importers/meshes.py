"""A dataset from folders of part meshes: one folder per object, one mesh file per part.

Input::

    DIR/<category>/<object>/<part>.{obj,stl,ply,off,glb,gltf}   parts in their assembled pose
    DIR/<category>/<object>/order.txt                            optional: the given assembly order

Every folder under DIR that directly holds mesh files is an object; its shape id is its path
relative to DIR (``table/table_lack_0825``; DIR's own name when DIR itself holds the meshes). The
category is ``--category`` if given, else the name of the object folder's parent folder. Parts
are the object's mesh files in natural order (``2_leg`` before ``10_leg``); a GLB/glTF scene
counts as one part (its geometries concatenated with their node transforms). ``order.txt`` holds
one line of part file names (with or without extension) or 0-based indices into that order; it
becomes the record's ``given_order`` (then every object needs one). Other files are ignored
(listed in the report).

Per part, ``n_points`` points are sampled (area-weighted, then FPS) with a generator fixed by
(seed, the object folder's own name): not by the shape id, which depends on where the import started
(``applaro`` imported alone, ``Bench/applaro`` with its siblings), so an object samples the same
points, and scores the same, either way; :func:`build_assembly` computes frames, scale, groups (geometry only: there are
no semantic labels), reflection flags and contacts. Splits: every shape in ``test``, or with
``split_ratios`` (e.g. 70, 10, 20) a deterministic split per category by a hash of the shape id.
Bad objects are dropped and reported; if every object is bad, the build fails.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spaformer import safety
from spaformer.data.importers.common import (
    MESH_EXTENSIONS,
    BuildSettings,
    ImportResult,
    ShapeJob,
    SourceFormatError,
    TooManyPartsError,
    is_utf8_name,
    natural_key,
    printable_name,
    run_build,
    sample_part_points,
    shape_rng,
)
from spaformer.data.record import (
    DEFAULT_MAX_PARTS,
    DEFAULT_POINTS_PER_PART,
    Assembly,
    BuildConfig,
    build_assembly,
)
from spaformer.data.store import SPLIT_NAMES

ORDER_FILE = "order.txt"


@dataclass(frozen=True)
class MeshFolderConfig:
    """What to build from a folder of part meshes."""

    root: Path
    category: str | None = None
    n_points: int = DEFAULT_POINTS_PER_PART
    max_parts: int = DEFAULT_MAX_PARTS
    seed: int = 0
    split_ratios: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        BuildConfig(self.n_points, self.max_parts)
        if self.split_ratios is not None:
            r = self.split_ratios
            if len(r) != 3 or min(r) < 0 or sum(r) <= 0:
                raise ValueError(
                    f"--split-ratios needs three non-negative numbers (train, val, test) with a "
                    f"positive sum, got {','.join(str(v) for v in r)}"
                )
        if self.category is not None and not self.category.strip():
            raise ValueError("--category must not be empty")


def parse_split_ratios(text: str) -> tuple[float, float, float]:
    """``"70,10,20"`` -> (70.0, 10.0, 20.0); raises ValueError naming the flag."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--split-ratios: expected three numbers like 70,10,20, got {text!r}") from None
    if len(values) != 3:
        raise ValueError(f"--split-ratios: expected three numbers like 70,10,20, got {text!r}")
    return values  # type: ignore[return-value]


def is_mesh_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in MESH_EXTENSIONS


def find_objects(root: Path) -> list[Path]:
    """Object folders under ``root`` (folders that directly hold mesh files; links followed), sorted."""
    root = Path(root)
    if (problem := safety.not_a_dir(root, "mesh root directory")) is not None:
        raise SourceFormatError(problem)
    found, seen = [], set()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        real = os.path.realpath(dirpath)
        if real in seen:  # a symlink cycle or a folder linked twice
            dirnames.clear()
            continue
        seen.add(real)
        dirnames.sort()
        if any(Path(f).suffix.lower() in MESH_EXTENSIONS for f in filenames):
            found.append(Path(dirpath))
    return sorted(found, key=lambda p: natural_key(p.relative_to(root).as_posix()))


def part_files(obj_dir: Path) -> list[Path]:
    """An object's part meshes in natural order of their names. A mesh name that is not a regular
    file (a FIFO, a device, a link to one, a folder, a broken link) is refused, never skipped: the
    shape would silently be built with fewer parts. A mesh name that is not UTF-8 is refused naming
    the folder (part names go into the dataset's ``shapes.json``)."""
    for p in obj_dir.iterdir():
        if p.suffix.lower() in MESH_EXTENSIONS and not is_utf8_name(p.name):
            raise SourceFormatError(f"{printable_name(obj_dir)}: holds a mesh file whose name is not UTF-8 text "
                                    f"('{printable_name(p.name)}'); rename it")
        if p.suffix.lower() in MESH_EXTENSIONS and not p.is_file():
            kind = ("a broken link" if p.is_symlink() and not p.exists() else "a folder" if p.is_dir()
                    else "not a regular file (a FIFO, socket or device, or a link to one)")
            raise SourceFormatError(f"{p}: a part file that is {kind}; remove it or replace it by a mesh file")
    return sorted((p for p in obj_dir.iterdir() if is_mesh_file(p)), key=lambda p: natural_key(p.name))


def read_order(path: Path, names: Sequence[str]) -> list[int]:
    """Part indices of ``order.txt`` (names with or without extension, or 0-based indices)."""
    tokens = path.read_text().split()
    lookup: dict[str, int] = {}
    for i, name in enumerate(names):
        lookup[name] = i
        lookup.setdefault(Path(name).stem, i)
    order = []
    for tok in tokens:
        if tok in lookup:
            order.append(lookup[tok])
        elif tok.isdigit():
            order.append(int(tok))
        else:
            raise SourceFormatError(f"{path}: {tok!r} is neither a part file of the folder nor a part index")
    if sorted(order) != list(range(len(names))):
        raise SourceFormatError(
            f"{path}: the order must name each of the {len(names)} parts exactly once "
            f"(got {len(order)} entries: {' '.join(tokens[:20])})"
        )
    return order


def build_object(job: ShapeJob) -> Assembly:
    """The record of one object folder (runs in a worker). Raises SHAPE_ERRORS for a bad object."""
    a = job.args
    if a.get("bad_name"):  # found by plan_meshes: the folder's name cannot become a shape id
        raise SourceFormatError(a["bad_name"])
    obj_dir = Path(a["dir"])
    files = part_files(obj_dir)
    if len(files) > a["max_parts"]:
        raise TooManyPartsError(
            f"shape {job.shape_id!r}: has {len(files)} part files, more than the limit of {a['max_parts']}"
        )
    names = [f.name for f in files]
    order = None
    if a["with_orders"]:
        order = read_order(obj_dir / ORDER_FILE, names)
    rng = shape_rng(a["seed"], a["seed_key"])
    points = [
        sample_part_points([f], a["n_points"], rng, f"shape {job.shape_id!r} part {i} ({f.name})")
        for i, f in enumerate(files)
    ]
    return build_assembly(
        points,
        shape_id=job.shape_id,
        category=job.category,
        given_order=order,
        part_names=[f.stem for f in files],
        config=BuildConfig(n_points=a["n_points"], max_parts=a["max_parts"]),
    )


def hash_splits(
    kept: Sequence[tuple[str, str]], ratios: tuple[float, float, float] | None, seed: int
) -> dict[str, list[str]]:
    """Splits of (id, category) pairs: all in test, or per category by ratio in order of an id hash.

    Within a category the ids are ordered by ``sha1(seed:id)``; the first ``round(n * r_train)``
    go to train, the next ``round(n * (r_train + r_val)) - round(n * r_train)`` to val, the rest
    to test. Stable: a shape's rank does not depend on the other shapes' names.
    """
    if ratios is None:
        return {"test": [sid for sid, _ in kept]}
    total = sum(ratios)
    out: dict[str, list[str]] = {s: [] for s in SPLIT_NAMES}
    for cat in sorted({c for _, c in kept}):
        ids = sorted(
            (sid for sid, c in kept if c == cat),
            key=lambda s: hashlib.sha1(f"{seed}:{s}".encode()).hexdigest(),
        )
        n = len(ids)
        a = round(n * ratios[0] / total)
        b = round(n * (ratios[0] + ratios[1]) / total)
        out["train"] += ids[:a]
        out["val"] += ids[a:b]
        out["test"] += ids[b:]
    return out


def plan_meshes(config: MeshFolderConfig) -> tuple[list[ShapeJob], dict[str, Any]]:
    """The jobs (one per object folder) and notes (ignored files)."""
    root = Path(config.root)
    objects = find_objects(root)
    with_order = [d for d in objects if (d / ORDER_FILE).is_file()]
    with_orders = bool(with_order)
    if with_orders and len(with_order) != len(objects):
        missing = next(d for d in objects if not (d / ORDER_FILE).is_file())
        raise SourceFormatError(
            f"{root}: {ORDER_FILE} exists for {len(with_order)} of {len(objects)} "
            f"objects; given orders must exist for all objects or none (missing e.g. in "
            f"{missing})"
        )
    jobs, ignored = [], []
    for d in objects:
        rel = d.relative_to(root).as_posix()
        sid = rel if rel != "." else root.absolute().name
        category = config.category or (d.absolute().parent.name or "object")
        bad = next((n for n in (*Path(sid).parts, category) if not is_utf8_name(n)), None)
        if bad is not None:  # its shape is dropped (reported) by build_object, the others are built
            sid, category = printable_name(sid), printable_name(category)
            message = (f"{printable_name(d)}: the folder name '{printable_name(bad)}' is not UTF-8 text (shape ids "
                       f"and categories are folder names); rename it")
            jobs.append(ShapeJob(sid, category, inputs=(), args={"bad_name": message}))
            continue
        for f in sorted(d.iterdir()):
            if f.is_file() and not is_mesh_file(f) and f.name != ORDER_FILE:
                ignored.append(f"{sid}/{printable_name(f.name)}")
        jobs.append(
            ShapeJob(
                sid,
                category,
                inputs=(str(d),),
                args={
                    "dir": str(d),
                    "n_points": config.n_points,
                    "max_parts": config.max_parts,
                    "seed": config.seed,
                    "seed_key": d.absolute().name,  # the folder's name, wherever the import started
                    "with_orders": with_orders,
                },
            )
        )
    return jobs, {"ignored_files": ignored, "given_orders": with_orders}


def import_meshes(config: MeshFolderConfig, settings: BuildSettings) -> ImportResult:
    """Build a dataset from a folder of part meshes (see the module docstring)."""
    jobs, notes = plan_meshes(config)
    if not jobs:
        raise SourceFormatError(
            f"{config.root}: no mesh files found (looked for {', '.join(MESH_EXTENSIONS)} in every folder)"
        )
    params = {
        "root": str(config.root),
        "category": config.category,
        "points_per_part": config.n_points,
        "max_parts": config.max_parts,
        "seed": config.seed,
        "split_ratios": list(config.split_ratios) if config.split_ratios else None,
    }
    return run_build(
        jobs,
        build_object,
        importer="meshes",
        params=params,
        splits=lambda kept: hash_splits(kept, config.split_ratios, config.seed),
        settings=settings,
        notes=notes,
    )
