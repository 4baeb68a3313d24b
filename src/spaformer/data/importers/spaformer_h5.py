"""Import the published SPAFormer data: ``shapes_all.hdf5``, its row index, order files, split lists.

Input::

    H5                           datasets part_pcs (N, 20, M, 3), part_poses (N, 20, 7), part_ids
                                 (N, 20), geo_part_ids (N, 20), sym (N, 20, 3), contact_matrix
                                 (N, 20, 20, 4), length (N, 1), label (N, 1)
    index (next to H5 or --index) index_2_shape_ids.npy (row -> PartNet id, a plain array), or
                                 shape_ids_2_index.pkl (id -> row, a pickle: needs trust_pickle)
    --splits DIR                 <Cat>[_filtered].{train,val,test}.npy id lists (as for DGL)
    --orders DIR (optional)      <id>_level<L>.txt: one line of part indices, order[k] = part at step k

Row r holds ``length[r]`` parts in its first slots; ``label[r]`` indexes :data:`H5_LABELS`, and
must agree with the category of the split list that names the shape. Kept as the source has
them: points, poses, groups, flags, contacts, orders, splits (see :func:`record_from_source`).
Rows of length 0 (the published build leaves shapes over 20 parts unwritten) and shapes over
``max_parts`` are dropped and reported; a missing dataset, index entry or order file is an
error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from spaformer import safety
from spaformer.data.importers.common import (
    Drop,
    ImportResult,
    SourceFormatError,
    load_pickle,
    record_from_source,
    write_records,
)
from spaformer.data.importers.dgl import level_of, read_split_lists
from spaformer.data.record import DEFAULT_MAX_PARTS, Assembly
from spaformer.data.store import SPLIT_NAMES, prepare_output_dir

H5_KEYS = ("part_pcs", "part_poses", "part_ids", "geo_part_ids", "sym", "contact_matrix", "length", "label")
# The label list of the published HDF5 (PartNet's 24 categories in the order of its build script).
H5_LABELS = (
    "Bag",
    "Bed",
    "Bottle",
    "Bowl",
    "Chair",
    "Clock",
    "Dishwasher",
    "Display",
    "Door",
    "Earphone",
    "Faucet",
    "Hat",
    "Keyboard",
    "Knife",
    "Lamp",
    "Laptop",
    "Microwave",
    "Mug",
    "StorageFurniture",
    "Refrigerator",
    "Scissors",
    "TrashCan",
    "Vase",
    "Table",
)
INDEX_NPY = "index_2_shape_ids.npy"
INDEX_PKL = "shape_ids_2_index.pkl"


@dataclass(frozen=True)
class SpaformerH5Config:
    """What to import: the HDF5 file, split and order folders, the row index, pickle trust."""

    h5: Path
    splits: Path
    orders: Path | None = None
    index: Path | None = None
    trust_pickle: bool = False
    max_parts: int = DEFAULT_MAX_PARTS
    recompute: frozenset[str] = frozenset()


def read_row_index(config: SpaformerH5Config, num_rows: int) -> dict[str, int]:
    """{shape id: row}: from ``index_2_shape_ids.npy`` (no pickle) or ``shape_ids_2_index.pkl``."""
    if config.index is not None:
        path = Path(config.index)
        if (problem := safety.not_a_file(path, "row index file")) is not None:
            raise SourceFormatError(problem)
    else:
        here = Path(config.h5).parent
        path = here / INDEX_NPY if (here / INDEX_NPY).is_file() else here / INDEX_PKL
        if not path.is_file():
            raise SourceFormatError(
                f"{config.h5}: no row index next to it ({INDEX_NPY} or {INDEX_PKL}); give one with --index"
            )
    if path.suffix == ".npy":
        try:
            rows = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise SourceFormatError(f"{path}: not a readable plain .npy array ({e})") from e
        if rows.ndim != 1 or not np.issubdtype(rows.dtype, np.integer):
            raise SourceFormatError(
                f"{path}: expected a 1-D integer array (row -> shape id), got {rows.dtype} {rows.shape}"
            )
        index = {str(v): r for r, v in enumerate(rows.tolist())}
    else:
        mapping = load_pickle(path, config.trust_pickle, "the id -> row index")
        if not isinstance(mapping, dict):
            raise SourceFormatError(
                f"{path}: expected a dict (shape id -> row), got {type(mapping).__name__}"
            )
        index = {str(k): int(v) for k, v in mapping.items()}
    bad = [(s, r) for s, r in index.items() if not 0 <= r < num_rows]
    if bad:
        raise SourceFormatError(
            f"{path}: shape {bad[0][0]} maps to row {bad[0][1]}, outside the {num_rows} rows of {config.h5}"
        )
    return index


def read_order_file(orders: Path, shape_id: str, category: str) -> np.ndarray:
    """``<id>_level<L>.txt`` (the category's level first, then 3, then 1) -> (P,) int64."""
    tried = []
    for level in dict.fromkeys((level_of(category, None), 3, 1)):
        path = Path(orders) / f"{shape_id}_level{level}.txt"
        tried.append(path.name)
        if path.is_file():
            tokens = path.read_text().split()
            if not tokens or not all(t.lstrip("-").isdigit() for t in tokens):
                raise SourceFormatError(f"{path}: expected one line of integer part indices")
            return np.asarray([int(t) for t in tokens], dtype=np.int64)
    raise SourceFormatError(f"{orders}: no order file for shape {shape_id} (looked for {', '.join(tried)})")


def _check_datasets(f: Any, path: Path) -> int:
    missing = [k for k in H5_KEYS if k not in f]
    if missing:
        raise SourceFormatError(f"{path}: missing dataset {missing[0]!r} (has {', '.join(sorted(f.keys()))})")
    n = f["part_pcs"].shape[0]
    slots = f["part_pcs"].shape[1] if f["part_pcs"].ndim == 4 else -1
    expect = {
        "part_pcs": 4,
        "part_poses": 3,
        "part_ids": 2,
        "geo_part_ids": 2,
        "sym": 3,
        "contact_matrix": 4,
        "length": 2,
        "label": 2,
    }
    for key, ndim in expect.items():
        ds = f[key]
        if (
            ds.ndim != ndim
            or ds.shape[0] != n
            or (ndim > 1 and key not in ("length", "label") and ds.shape[1] != slots)
        ):
            raise SourceFormatError(
                f"{path}: dataset {key!r} has shape {ds.shape}, which does not fit "
                f"part_pcs {f['part_pcs'].shape}"
            )
    return n


def import_spaformer_h5(
    config: SpaformerH5Config, out_dir: Path, overwrite: bool = False, progress: bool = True
) -> ImportResult:
    """Import the published SPAFormer HDF5 into a dataset at ``out_dir`` (atomic; nothing on error)."""
    try:
        import h5py
    except ImportError:
        raise ValueError(f"{config.h5}: reading HDF5 needs h5py (pip install 'spaformer[h5]')") from None

    h5_path = Path(config.h5)
    prepare_output_dir(out_dir, overwrite)  # fail before reading if the output exists
    if (problem := safety.not_a_file(h5_path, "HDF5 file")) is not None:
        raise SourceFormatError(problem)
    splits, cat_of = read_split_lists(Path(config.splits))
    try:
        f = h5py.File(h5_path, "r")
    except OSError as e:
        raise SourceFormatError(f"{h5_path}: not a readable HDF5 file ({e})") from e
    with f:
        n_rows = _check_datasets(f, h5_path)
        index = read_row_index(config, n_rows)
        lengths = np.asarray(f["length"][:, 0])
        labels = np.asarray(f["label"][:, 0])
        records: list[Assembly] = []
        dropped: list[Drop] = []
        ids = [sid for split in SPLIT_NAMES for sid in splits[split]]
        for sid in tqdm(
            ids, desc="import-spaformer: reading", unit="shape", disable=None if progress else True
        ):
            cat = cat_of[sid]
            if sid not in index:
                raise SourceFormatError(
                    f"{config.splits}: shape {sid} ({cat}) has no row in the index of {h5_path}"
                )
            row = index[sid]
            p = int(lengths[row])
            if p == 0:
                dropped.append(
                    Drop(
                        sid,
                        cat,
                        "EmptyRow",
                        f"shape {sid!r}: row {row} of {h5_path.name} has length "
                        f"0 (not written by the published build, which skips shapes over 20 parts)",
                    )
                )
                continue
            if p > config.max_parts:
                dropped.append(
                    Drop(
                        sid,
                        cat,
                        "TooManyPartsError",
                        f"shape {sid!r}: has {p} parts, more than the limit of {config.max_parts}",
                    )
                )
                continue
            label = int(labels[row])
            if not 0 <= label < len(H5_LABELS) or H5_LABELS[label] != cat:
                got = H5_LABELS[label] if 0 <= label < len(H5_LABELS) else f"label {label}"
                raise SourceFormatError(
                    f"{h5_path}: row {row} (shape {sid}) is {got}, but the split lists put it in {cat}"
                )
            order = read_order_file(config.orders, sid, cat) if config.orders is not None else None
            records.append(
                record_from_source(
                    shape_id=sid,
                    category=cat,
                    part_pcs=f["part_pcs"][row, :p],
                    part_poses=f["part_poses"][row, :p],
                    sem_labels=[f"{cat}:{int(v)}" for v in f["part_ids"][row, :p]],
                    geo_ids=f["geo_part_ids"][row, :p],
                    sym=f["sym"][row, :p],
                    contact_matrix=f["contact_matrix"][row, :p, :p],
                    given_order=order,
                    recompute=config.recompute,
                    name=f"{h5_path} row {row} (shape {sid})",
                )
            )
    source = {
        "root": str(h5_path),
        "format": "spaformer-hdf5",
        "splits_dir": str(config.splits),
        "orders_dir": str(config.orders) if config.orders else None,
        "max_parts": config.max_parts,
        "recompute": sorted(config.recompute),
    }
    return write_records(
        out_dir,
        records,
        splits,
        dropped,
        importer="import-spaformer",
        source=source,
        overwrite=overwrite,
        progress=progress,
    )
