"""Import the prepared PartNet-Assembly files of the published DGL code (one file per shape).

Input (the layout of Generative-3D-Part-Assembly's ``prepare_data/``)::

    DIR/<Cat>.{train,val,test}.npy                                    1-D arrays of PartNet ids
    DIR/shape_data/<id>_level<L>.npy                                  a pickled dict per shape
    DIR/contact_points/pairs_with_contact_points_<id>_level<L>.npy    (P, P, 4) float array

The per-shape dict holds ``part_pcs`` (P, N, 3) points in each part's frame, ``part_poses``
(P, 7) ``[t, q(wxyz)]``, ``part_ids`` (P,) semantic ids, ``geo_part_ids`` (P,) groups and ``sym``
(P, 3) mirror flags. It is a pickle, so it is read only with ``trust_pickle`` (and then by a
numpy-only unpickler); the split lists and contact matrices are plain arrays, read without
pickle. Split files named ``<Cat>_filtered.<split>.npy`` are accepted too.

Kept as the source has them: points, poses (quaternions normalised, sign flipped to qw >= 0),
groups (renumbered by first appearance), flags, contacts (flag-1 entries of the matrix become
rows ``[i, j, x, y, z]``), splits. Scale 1 and centre 0: the source's normalised frame is ours.
Semantic labels are ``<Cat>:<part_id>``. Shapes over ``max_parts`` are dropped and reported (the
published loader skips them too); any malformed or missing file is an error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from spaformer import safety
from spaformer.data.importers.common import (
    Drop,
    ImportResult,
    SourceFormatError,
    collect_splits,
    load_id_list,
    load_pickled_npy,
    record_from_source,
    write_records,
)
from spaformer.data.importers.partnet import CATEGORY_LEVELS, EXTRA_CATEGORY_LEVELS
from spaformer.data.record import DEFAULT_MAX_PARTS, Assembly
from spaformer.data.store import SPLIT_NAMES, prepare_output_dir

SHAPE_KEYS = ("part_pcs", "part_poses", "part_ids", "geo_part_ids", "sym")
_SPLIT_FILE = re.compile(r"^(?P<cat>[A-Za-z]+?)(?:_filtered)?\.(?P<split>train|val|test)\.npy$")


@dataclass(frozen=True)
class DGLConfig:
    """What to import: the DGL data directory, pickle trust, part limit, fields to recompute."""

    root: Path
    trust_pickle: bool = False
    max_parts: int = DEFAULT_MAX_PARTS
    recompute: frozenset[str] = frozenset()
    level: int | None = None  # None: the category's PartNet-Assembly level


def find_split_lists(root: Path) -> dict[tuple[str, str], Path]:
    """{(category, split): path} of the ``<Cat>[_filtered].<split>.npy`` files in ``root``."""
    root = Path(root)
    if (problem := safety.not_a_dir(root)) is not None:
        raise SourceFormatError(problem)
    found: dict[tuple[str, str], Path] = {}
    for path in sorted(root.iterdir()):
        m = _SPLIT_FILE.match(path.name)
        if not m or not path.is_file():
            continue
        key = (m["cat"], m["split"])
        if key in found:
            raise SourceFormatError(
                f"{root}: two split lists for {key[0]} {key[1]}: {found[key].name} and {path.name}"
            )
        found[key] = path
    if not found:
        raise SourceFormatError(f"{root}: no split lists (<Cat>.train.npy, <Cat>.val.npy, <Cat>.test.npy)")
    return found


def read_split_lists(root: Path) -> tuple[dict[str, list[str]], dict[str, str]]:
    """({split: ids in file order}, {id: category}) from the split lists; an id in two lists is an error."""
    found = sorted(find_split_lists(root).items())
    return collect_splits((cat, split, path, lambda p=path: load_id_list(p)) for (cat, split), path in found)


def level_of(category: str, override: int | None) -> int:
    if override is not None:
        return override
    return {**CATEGORY_LEVELS, **EXTRA_CATEGORY_LEVELS}.get(category, 3)


def read_dgl_shape(root: Path, shape_id: str, category: str, level: int, config: DGLConfig) -> Assembly:
    """The record of one shape from its dict and contact matrix (see the module docstring)."""
    shape_path = Path(root) / "shape_data" / f"{shape_id}_level{level}.npy"
    data = load_pickled_npy(shape_path, config.trust_pickle, "the DGL per-shape dict")
    if not isinstance(data, dict):
        raise SourceFormatError(
            f"{shape_path}: expected a dict with keys {', '.join(SHAPE_KEYS)}, got {type(data).__name__}"
        )
    missing = [k for k in SHAPE_KEYS if k not in data]
    if missing:
        raise SourceFormatError(f"{shape_path}: missing key {missing[0]!r} (has {', '.join(map(str, data))})")
    contact = None
    if "contacts" not in config.recompute:
        contact_name = f"pairs_with_contact_points_{shape_id}_level{level}.npy"
        contact_path = Path(root) / "contact_points" / contact_name
        contact = load_pickled_npy(contact_path, config.trust_pickle, "the contact matrix")
    part_ids = np.asarray(data["part_ids"]).reshape(-1)
    return record_from_source(
        shape_id=shape_id,
        category=category,
        part_pcs=np.asarray(data["part_pcs"]),
        part_poses=np.asarray(data["part_poses"]),
        sem_labels=[f"{category}:{int(v)}" for v in part_ids],
        geo_ids=np.asarray(data["geo_part_ids"]).reshape(-1),
        sym=np.asarray(data["sym"]),
        contact_matrix=contact,
        recompute=config.recompute,
        name=str(shape_path),
    )


def import_dgl(
    config: DGLConfig, out_dir: Path, overwrite: bool = False, progress: bool = True
) -> ImportResult:
    """Import a DGL data directory into a dataset at ``out_dir`` (atomic; nothing on error)."""
    root = Path(config.root)
    prepare_output_dir(out_dir, overwrite)  # fail before reading if the output exists
    splits, cat_of = read_split_lists(root)
    ids = [sid for split in SPLIT_NAMES for sid in splits[split]]
    records: list[Assembly] = []
    dropped: list[Drop] = []
    for sid in tqdm(ids, desc="import-dgl: reading", unit="shape", disable=None if progress else True):
        cat = cat_of[sid]
        record = read_dgl_shape(root, sid, cat, level_of(cat, config.level), config)
        if record.num_parts > config.max_parts:
            dropped.append(
                Drop(
                    sid,
                    cat,
                    "TooManyPartsError",
                    f"shape {sid!r}: has {record.num_parts} parts, more than the limit of {config.max_parts}",
                )
            )
        else:
            records.append(record)
    source = {
        "root": str(root),
        "format": "dgl",
        "max_parts": config.max_parts,
        "recompute": sorted(config.recompute),
        "level": config.level,
    }
    return write_records(
        out_dir,
        records,
        splits,
        dropped,
        importer="import-dgl",
        source=source,
        overwrite=overwrite,
        progress=progress,
    )
