"""PartNet-Assembly from raw PartNet: hierarchy walk, level selection, sampling, official splits.

Input (PartNet v0 layout)::

    PARTNET_ROOT/<anno_id>/result_after_merging.json   the part tree (name, id, objs, children)
    PARTNET_ROOT/<anno_id>/objs/<mesh>.obj              mesh pieces in the assembled pose, y up
                         (or textured_objs/<mesh>.obj, the PartNet-Mobility layout)
    PARTNET_ROOT/<anno_id>/meta.json                    optional: {"model_cat": ...}
    STATS/after_merging_label_ids/<Cat>-level-<L>.txt   "<label id> <path> <leaf|subcomponents>"
    STATS/train_val_test_split/<Cat>.<split>.json       [{"anno_id", "model_id"}, ...]
    STATS/all_valid_anno_info.txt                       optional: "<anno_id> <version> <Cat> ..."

PARTNET_ROOT may also be the folder that holds ``data_v0/``. A shape's parts at level L are the
tree nodes whose path (names joined by "/" from the root) is listed in ``<Cat>-level-<L>.txt``:
the walk stops at such a node; a leaf that is not listed is taken as it is. Each part's mesh is
the union of its node's ``objs``. Per part, ``n_points`` points are sampled (area-weighted, then
FPS) with a generator fixed by (seed, anno_id), so a shape's record does not depend on which
worker built it or when. Semantic labels are the node paths (groups need equal paths); part
names are ``<name>#<node id>``. Everything else (canonical frames, scale, groups, reflection
flags, contacts) is :func:`build_assembly`'s.

Dropped (reported, not fatal): shapes with more than ``max_parts`` parts, a missing or malformed
hierarchy, a missing or unreadable mesh, a degenerate part, an unknown category, and (unless
``keep_unsplit``) shapes in no official split. A build in which every shape is dropped is an
error.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spaformer import safety
from spaformer.data.categories import CATEGORIES
from spaformer.data.importers.common import (
    BuildSettings,
    Drop,
    ImportResult,
    ShapeJob,
    SourceFormatError,
    TooManyPartsError,
    collect_splits,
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

HIERARCHY_FILE = "result_after_merging.json"
# The 21 PartNet-Assembly categories and their PartNet levels (level 1 for the five simple ones).
CATEGORY_LEVELS: dict[str, int] = {
    "Bag": 1,
    "Bed": 3,
    "Bottle": 3,
    "Bowl": 1,
    "Chair": 3,
    "Clock": 3,
    "Dishwasher": 3,
    "Display": 3,
    "Door": 3,
    "Earphone": 3,
    "Faucet": 3,
    "Hat": 1,
    "Knife": 3,
    "Lamp": 3,
    "Laptop": 1,
    "Mug": 1,
    "StorageFurniture": 3,
    "Refrigerator": 3,
    "TrashCan": 3,
    "Vase": 3,
    "Table": 3,
}
# PartNet's three other categories (not in PartNet-Assembly), selectable with --categories.
EXTRA_CATEGORY_LEVELS: dict[str, int] = {"Keyboard": 1, "Microwave": 3, "Scissors": 1}
DEFAULT_CATEGORIES = tuple(CATEGORY_LEVELS)
assert set(DEFAULT_CATEGORIES) == set(CATEGORIES), "the PartNet levels must cover the 21 categories"


@dataclass(frozen=True)
class PartNetConfig:
    """What to build: roots, categories, points per part, part limit, seed, unsplit shapes."""

    root: Path
    stats: Path
    categories: tuple[str, ...] = DEFAULT_CATEGORIES
    n_points: int = DEFAULT_POINTS_PER_PART
    max_parts: int = DEFAULT_MAX_PARTS
    seed: int = 0
    keep_unsplit: bool = False

    def __post_init__(self) -> None:
        known = {**CATEGORY_LEVELS, **EXTRA_CATEGORY_LEVELS}
        for cat in self.categories:
            if cat not in known:
                raise ValueError(f"unknown PartNet category {cat!r}; choose from {', '.join(sorted(known))}")
        if not self.categories:
            raise ValueError("no categories selected")
        BuildConfig(self.n_points, self.max_parts)  # validates both


@dataclass(frozen=True)
class PartNode:
    """A selected part: its path, name, node id and mesh names."""

    path: str
    name: str
    node_id: int
    objs: tuple[str, ...]


def category_level(category: str) -> int:
    return {**CATEGORY_LEVELS, **EXTRA_CATEGORY_LEVELS}[category]


# ----------------------------------------------------------------------------------------------
# Stats files


def read_level_paths(stats: Path, category: str, level: int) -> frozenset[str]:
    """Node paths listed in ``after_merging_label_ids/<Cat>-level-<L>.txt``."""
    path = Path(stats) / "after_merging_label_ids" / f"{category}-level-{level}.txt"
    if (problem := safety.not_a_file(path, "level file", missing="level file missing")) is not None:
        raise SourceFormatError(f"{problem} (needed for {category} at level {level})")
    paths = set()
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 2 or not fields[0].isdigit():
            raise SourceFormatError(f"{path}:{line_no}: expected '<label id> <path> <leaf|subcomponents>'")
        paths.add(fields[1])
    if not paths:
        raise SourceFormatError(f"{path}: lists no part paths")
    return frozenset(paths)


def read_official_splits(
    stats: Path, categories: Sequence[str]
) -> tuple[dict[str, list[str]], dict[str, str]]:
    """Official splits -> ({split: anno ids in file order}, {anno id: category}) for ``categories``."""
    split_dir = Path(stats) / "train_val_test_split"
    if (problem := safety.not_a_dir(split_dir, "split directory")) is not None:
        raise SourceFormatError(problem)
    files = [(cat, split, split_dir / f"{cat}.{split}.json") for cat in categories for split in SPLIT_NAMES]
    return collect_splits(
        (cat, split, path, lambda p=path: _read_split_json(p)) for cat, split, path in files
    )


def _read_split_json(path: Path) -> list[str]:
    if (problem := safety.not_a_file(path, "split file", missing="split file missing")) is not None:
        raise SourceFormatError(problem)
    try:
        return [str(e["anno_id"]) for e in json.loads(path.read_text())]
    except (json.JSONDecodeError, TypeError, KeyError) as e:
        raise SourceFormatError(f"{path}: expected a JSON list of {{'anno_id', 'model_id'}} ({e})") from e


def read_anno_categories(stats: Path) -> dict[str, str]:
    """``all_valid_anno_info.txt`` -> {anno id: category} (empty if the file is absent)."""
    path = Path(stats) / "all_valid_anno_info.txt"
    if not path.is_file():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        fields = line.split()
        if len(fields) >= 3:
            out[fields[0]] = fields[2]
    return out


def find_shape_dirs(root: Path) -> dict[str, Path]:
    """{anno id: folder} of the numeric folders under PARTNET_ROOT (or PARTNET_ROOT/data_v0)."""
    root = Path(root)
    if (problem := safety.not_a_dir(root, "PartNet root directory")) is not None:
        raise SourceFormatError(problem)
    if (root / "data_v0").is_dir():
        root = root / "data_v0"
    dirs = sorted(root.iterdir(), key=lambda p: p.name)
    return {p.name: p for p in dirs if p.is_dir() and p.name.isdigit()}


def _meta_category(shape_dir: Path) -> str | None:
    path = shape_dir / "meta.json"
    if not path.is_file():
        return None
    try:
        cat = json.loads(path.read_text()).get("model_cat")
    except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
        return None
    return cat if isinstance(cat, str) else None


# ----------------------------------------------------------------------------------------------
# One shape


def read_hierarchy(path: Path) -> dict[str, Any]:
    """The root node of ``result_after_merging.json`` (a list holding one node); checks every node."""
    if (problem := safety.not_a_file(path, "hierarchy file", missing="hierarchy file missing")) is not None:
        raise SourceFormatError(problem)
    try:
        tree = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SourceFormatError(f"{path}: not valid JSON ({e})") from e
    if isinstance(tree, list):
        if len(tree) != 1:
            raise SourceFormatError(f"{path}: expected a list with one root node, got {len(tree)} entries")
        tree = tree[0]
    stack = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, dict) or not isinstance(node.get("name"), str) or "id" not in node:
            raise SourceFormatError(f"{path}: a node lacks its 'name' or 'id' (got {str(node)[:80]})")
        objs = node.get("objs", [])
        if not isinstance(objs, list) or not all(isinstance(o, str) for o in objs):
            raise SourceFormatError(
                f"{path}: node {node['id']} ({node['name']}): 'objs' must be a list of names"
            )
        children = node.get("children", [])
        if not isinstance(children, list):
            raise SourceFormatError(f"{path}: node {node['id']} ({node['name']}): 'children' must be a list")
        stack.extend(children)
    return tree


def select_parts(root: Mapping[str, Any], level_paths: frozenset[str]) -> list[PartNode]:
    """The parts at a level: depth-first, children in file order; stop at listed paths and leaves."""
    parts: list[PartNode] = []

    def walk(node: Mapping[str, Any], prefix: str) -> None:
        path = f"{prefix}/{node['name']}" if prefix else node["name"]
        children = node.get("children") or []
        if path in level_paths or not children:
            parts.append(PartNode(path, node["name"], int(node["id"]), tuple(node.get("objs", []))))
            return
        for child in children:
            walk(child, path)

    walk(root, "")
    return parts


def mesh_file(shape_dir: Path, obj: str) -> Path:
    """``objs/<obj>.obj``, else ``textured_objs/<obj>.obj``; SourceFormatError if neither exists."""
    for sub in ("objs", "textured_objs"):
        path = shape_dir / sub / f"{obj}.obj"
        if path.is_file():
            return path
        if path.exists():  # a folder, FIFO or device where the mesh should be: say so
            raise SourceFormatError(str(safety.not_a_file(path, "mesh file")))
    raise SourceFormatError(
        f"{shape_dir / 'objs' / (obj + '.obj')}: mesh file referenced by "
        f"{HIERARCHY_FILE} does not exist (nor in textured_objs/)"
    )


def build_shape(job: ShapeJob) -> Assembly:
    """The record of one PartNet shape (runs in a worker). Raises SHAPE_ERRORS for a bad shape."""
    a = job.args
    shape_dir = Path(a["dir"])
    tree = read_hierarchy(shape_dir / HIERARCHY_FILE)
    parts = select_parts(tree, frozenset(a["level_paths"]))
    if len(parts) > a["max_parts"]:
        raise TooManyPartsError(
            f"shape {job.shape_id!r}: has {len(parts)} parts at level {a['level']}, more "
            f"than the limit of {a['max_parts']}"
        )
    rng = shape_rng(a["seed"], job.shape_id)
    points = []
    for i, part in enumerate(parts):
        name = f"shape {job.shape_id!r} part {i} ({part.path}, node {part.node_id})"
        if not part.objs:
            raise SourceFormatError(f"{shape_dir / HIERARCHY_FILE}: {name} lists no mesh files")
        files = [mesh_file(shape_dir, o) for o in part.objs]
        points.append(sample_part_points(files, a["n_points"], rng, name))
    return build_assembly(
        points,
        shape_id=job.shape_id,
        category=job.category,
        sem_labels=[p.path for p in parts],
        part_names=[f"{p.name}#{p.node_id}" for p in parts],
        config=BuildConfig(n_points=a["n_points"], max_parts=a["max_parts"]),
    )


# ----------------------------------------------------------------------------------------------
# The build


@dataclass
class PartNetPlan:
    """The jobs of a build, the shapes left out before building, the splits and notes."""

    jobs: list[ShapeJob]
    pre_dropped: list[Drop]
    splits: dict[str, list[str]]
    notes: dict[str, Any] = field(default_factory=dict)


def plan_partnet(config: PartNetConfig) -> PartNetPlan:
    """Find the shapes to build, their categories and levels, and the official splits."""
    dirs = find_shape_dirs(config.root)
    splits, split_cat = read_official_splits(config.stats, config.categories)
    anno_cat = read_anno_categories(config.stats)
    level_paths = {c: sorted(read_level_paths(config.stats, c, category_level(c))) for c in config.categories}
    jobs, dropped = [], []
    other_categories: dict[str, int] = {}
    for sid, shape_dir in dirs.items():
        cat = split_cat.get(sid) or anno_cat.get(sid) or _meta_category(shape_dir)
        if cat is None:
            dropped.append(
                Drop(
                    sid,
                    "",
                    "UnknownCategory",
                    f"shape {sid!r}: category unknown (no meta.json model_cat, not in the stats files)",
                )
            )
            continue
        if cat not in config.categories:
            other_categories[cat] = other_categories.get(cat, 0) + 1
            continue
        if sid not in split_cat and not config.keep_unsplit:
            dropped.append(
                Drop(
                    sid,
                    cat,
                    "NotInSplits",
                    f"shape {sid!r}: in no official {cat} split (pass "
                    f"--keep-unsplit to keep it outside the splits)",
                )
            )
            continue
        level = category_level(cat)
        jobs.append(
            ShapeJob(
                shape_id=sid,
                category=cat,
                inputs=tuple(str(shape_dir / n) for n in (HIERARCHY_FILE, "objs", "textured_objs")),
                args={
                    "dir": str(shape_dir),
                    "level": level,
                    "level_paths": level_paths[cat],
                    "n_points": config.n_points,
                    "max_parts": config.max_parts,
                    "seed": config.seed,
                },
            )
        )
    in_splits = {s for members in splits.values() for s in members}
    notes: dict[str, Any] = {
        "split_members_not_found": len(in_splits - set(dirs)),
        "unsplit_kept": sorted(j.shape_id for j in jobs if j.shape_id not in split_cat),
        "other_categories_skipped": dict(sorted(other_categories.items())),
    }
    return PartNetPlan(jobs, dropped, splits, notes)


def import_partnet(config: PartNetConfig, settings: BuildSettings) -> ImportResult:
    """Build PartNet-Assembly (see the module docstring) into ``settings.out_dir``."""
    plan = plan_partnet(config)
    params = {
        "root": str(config.root),
        "stats": str(config.stats),
        "categories": list(config.categories),
        "levels": {c: category_level(c) for c in config.categories},
        "points_per_part": config.n_points,
        "max_parts": config.max_parts,
        "seed": config.seed,
        "keep_unsplit": config.keep_unsplit,
    }
    return run_build(
        plan.jobs,
        build_shape,
        importer="partnet",
        params=params,
        splits=plan.splits,
        settings=settings,
        pre_dropped=plan.pre_dropped,
        notes=plan.notes,
    )
