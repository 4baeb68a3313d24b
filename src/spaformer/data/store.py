"""The packed on-disk dataset format (DESIGN section 4): atomic, versioned, memory-mapped.

A dataset is a directory::

    meta.json            {"format": "spaformer-assembly", "version": 1, counts, categories, ...}
    shapes.json          [{"id", "category", "scale", "center", "part_names"?}, ...] (one per shape)
    points.npy           (total_parts, N, 3) float32 canonical part points
    poses.npy            (total_parts, 7) float32 [t, q(wxyz)]
    sem_ids.npy          (total_parts,) int32 indices into meta["sem_labels"]
    geo_ids.npy          (total_parts,) int32 geometric group, local to the shape
    sym.npy              (total_parts, 3) bool
    part_offsets.npy     (S+1,) int64: parts of shape s are rows part_offsets[s]:part_offsets[s+1]
    contacts.npy         (K, 5) float32 [i, j, x, y, z], indices local to the shape
    contact_offsets.npy  (S+1,) int64
    orders/given.npy     (total_parts,) int64 per-shape permutations (only if the source has orders)
    splits/<name>.txt    shape ids, one per line

It is written to ``<dir>.tmp/`` and renamed into place when complete, so a reader never sees a
half-written dataset. Readers check the version and every array's dtype and shape and memory-map
the arrays, so one shape is read without loading the set. No pickle anywhere.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spaformer import safety
from spaformer.data.record import Assembly, InvalidAssemblyError

FORMAT_NAME = "spaformer-assembly"
FORMAT_VERSION = 1
SPLIT_NAMES = ("train", "val", "test")


class DatasetFormatError(ValueError):
    """A dataset directory is missing, of another format or version, or has a malformed file."""


class DatasetExistsError(FileExistsError):
    """The output directory exists and overwriting was not asked for."""


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_bytes_synced(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _save_npy(path: Path, arr: np.ndarray) -> None:
    with open(path, "wb") as f:
        np.save(f, np.ascontiguousarray(arr), allow_pickle=False)
        f.flush()
        os.fsync(f.fileno())


def _dump_json(obj: Any) -> bytes:
    return (json.dumps(obj, indent=1, sort_keys=True) + "\n").encode()


def prepare_output_dir(out_dir: str | os.PathLike, overwrite: bool) -> tuple[Path, Path]:
    """Check that ``out_dir`` may be written; return (final path, fresh temporary path beside it).

    Raises DatasetExistsError if it exists without ``overwrite``, PermissionError naming the
    directory if its parent is not writable.
    """
    out = Path(out_dir)
    safety.check_output_path(out, "--out")  # never the current directory, the package, ...
    if out.exists() and not overwrite:
        raise DatasetExistsError(f"output directory {out} already exists (pass --overwrite to replace it)")
    if out.exists() and not out.is_dir():
        raise DatasetExistsError(f"output path {out} exists and is not a directory")
    safety.check_replaceable(out, safety.DATASET_DIR, "--overwrite")  # only a dataset of ours is replaced
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PermissionError(f"cannot create the parent directory of {out}: {e.strerror}") from e
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"output directory {out} cannot be created: {parent} is not writable")
    tmp = out.with_name(out.name + ".tmp")
    if tmp.is_dir() and not tmp.is_symlink():
        shutil.rmtree(tmp)
    elif tmp.exists() or tmp.is_symlink():
        tmp.unlink()
    return out, tmp


def check_output_not_over_inputs(
    out_dir: str | os.PathLike, inputs: Iterable[str | os.PathLike | None], flag: str = "--out"
) -> None:
    """Refuse an output directory by :func:`spaformer.safety.check_output_path`: never an input, nor
    above one; never inside an input that is a dataset, a checkpoint or a run directory (a directory
    with meta.json, checkpoint.json or checkpoints/; other input folders, e.g. a mesh root, may hold
    the output). Raises UnsafeOutputError (a ValueError) naming the flag and the input."""
    given = [Path(raw) for raw in inputs if raw is not None]
    held = [p for p in given if p.is_dir() and any((p / m).exists() for m in ("meta.json", "checkpoint.json",
                                                                              "checkpoints"))]
    safety.check_output_path(out_dir, flag, inputs=held, sources=[p for p in given if p not in held])


def commit_output_dir(tmp: Path, out: Path) -> None:
    """Atomically move a completed ``tmp`` directory to ``out`` (replacing an old ``out``, which must be a
    dataset: :data:`spaformer.safety.DATASET_DIR`)."""
    _fsync_dir(tmp)
    safety.publish(tmp, out, safety.DATASET_DIR, None, "--overwrite")  # no marker: it would change the hash
    _fsync_dir(out.absolute().parent)


def write_dataset(
    out_dir: str | os.PathLike,
    assemblies: Iterable[Assembly],
    splits: Mapping[str, Sequence[str]],
    *,
    source: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    on_shape: Callable[[Assembly], None] | None = None,
    extra_files: Mapping[str, bytes] | None = None,
) -> Path:
    """Write assemblies and their splits as a packed dataset directory, atomically.

    assemblies: records of equal points-per-part; ``splits``: split name -> shape ids (every id
    must be one of the records); ``source``: build parameters recorded in meta.json. ``on_shape``
    is called after each record is taken (for progress bars). ``extra_files``: file name -> bytes
    written into the directory too (e.g. an importer's report), committed with it. Returns the
    final path.
    """
    out, tmp = prepare_output_dir(out_dir, overwrite)
    try:
        _write_into(tmp, assemblies, splits, dict(source or {}), on_shape)
        for name, data in (extra_files or {}).items():
            if Path(name).name != name or name in {"meta.json", "shapes.json"} or name.endswith(".npy"):
                raise ValueError(f"extra dataset file name {name!r} must be a plain file name that is not "
                                 f"part of the format")
            _write_bytes_synced(tmp / name, data)
        commit_output_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_into(tmp: Path, assemblies, splits, source, on_shape) -> None:
    tmp.mkdir(parents=True)
    pts, poses, sem, geo, sym, contacts, orders, shapes = [], [], [], [], [], [], [], []
    part_counts, contact_counts = [], []
    vocab: dict[str, int] = {}
    ids: set[str] = set()
    n_points = None
    any_order = None
    for a in assemblies:
        a.validate()
        if a.shape_id in ids:
            raise InvalidAssemblyError(f"shape id {a.shape_id!r} appears twice")
        if a.shape_id != a.shape_id.strip() or any(c in a.shape_id for c in "\n\r"):
            raise InvalidAssemblyError(f"shape id {a.shape_id!r} has surrounding blanks or a line break "
                                       "(split files hold one id per line)")
        ids.add(a.shape_id)
        if n_points is None:
            n_points = a.num_points
        elif a.num_points != n_points:
            raise InvalidAssemblyError(f"shape {a.shape_id!r} has {a.num_points} points per part, the "
                                       f"others {n_points}")
        has_order = a.given_order is not None
        if any_order is None:
            any_order = has_order
        elif any_order != has_order:
            raise InvalidAssemblyError(f"shape {a.shape_id!r}: given orders must exist for all shapes "
                                       "or none")
        pts.append(a.points)
        poses.append(a.poses)
        sem.append(np.asarray([vocab.setdefault(s, len(vocab)) for s in a.sem_labels], np.int32))
        geo.append(a.geo_ids)
        sym.append(a.sym)
        contacts.append(a.contacts)
        if has_order:
            orders.append(a.given_order)
        part_counts.append(a.num_parts)
        contact_counts.append(len(a.contacts))
        entry: dict[str, Any] = {
            "id": a.shape_id,
            "category": a.category,
            "scale": float(a.scale),
            "center": [float(v) for v in a.center],
        }
        if a.part_names is not None:
            entry["part_names"] = list(a.part_names)
        shapes.append(entry)
        if on_shape is not None:
            on_shape(a)
    if not shapes:
        raise InvalidAssemblyError("no shapes to write")
    for name, members in splits.items():
        if not isinstance(name, str) or not name or name != name.strip() or any(c in name for c in "/\\\n"):
            raise InvalidAssemblyError(f"split name {name!r} is not a plain file name")
        unknown = [s for s in members if s not in ids]
        if unknown:
            raise InvalidAssemblyError(f"split {name!r} names {len(unknown)} unknown shape ids, e.g. "
                                       f"{unknown[0]!r}")
    split_of: dict[str, str] = {}
    for name in (n for n in SPLIT_NAMES if n in splits):  # what open_dataset refuses is never written
        for sid in splits[name]:
            if split_of.setdefault(sid, name) != name:
                raise InvalidAssemblyError(f"shape id {sid!r} is in splits {split_of[sid]!r} and {name!r}; a shape "
                                           f"may be in one of {', '.join(SPLIT_NAMES)} only")
    part_offsets = np.concatenate([[0], np.cumsum(part_counts)]).astype(np.int64)
    contact_offsets = np.concatenate([[0], np.cumsum(contact_counts)]).astype(np.int64)
    arrays = {
        "points": np.concatenate(pts).astype(np.float32),
        "poses": np.concatenate(poses).astype(np.float32),
        "sem_ids": np.concatenate(sem).astype(np.int32),
        "geo_ids": np.concatenate(geo).astype(np.int32),
        "sym": np.concatenate(sym).astype(bool),
        "part_offsets": part_offsets,
        "contacts": np.concatenate(contacts).astype(np.float32).reshape(-1, 5),
        "contact_offsets": contact_offsets,
    }
    for name, arr in arrays.items():
        _save_npy(tmp / f"{name}.npy", arr)
    if any_order:
        (tmp / "orders").mkdir()
        _save_npy(tmp / "orders" / "given.npy", np.concatenate(orders).astype(np.int64))
    (tmp / "splits").mkdir()
    for name, members in splits.items():
        _write_bytes_synced(tmp / "splits" / f"{name}.txt", "".join(f"{s}\n" for s in members).encode())
    categories = sorted({s["category"] for s in shapes})
    meta = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "num_shapes": len(shapes),
        "num_parts": int(part_offsets[-1]),
        "num_contacts": int(contact_offsets[-1]),
        "points_per_part": int(n_points),
        "categories": categories,
        "sem_labels": list(vocab),
        "has_given_orders": bool(any_order),
        "splits": {name: len(members) for name, members in splits.items()},
        "source": source,
    }
    _write_bytes_synced(tmp / "shapes.json", _dump_json(shapes))
    _write_bytes_synced(tmp / "meta.json", _dump_json(meta))


def _load_json(path: Path) -> Any:
    if (problem := safety.not_a_file(path, missing="missing")) is not None:
        raise DatasetFormatError(problem)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetFormatError(f"{path}: not valid JSON ({e})") from e


def _load_npy(path: Path, dtype: np.dtype, shape: tuple[int | None, ...]) -> np.ndarray:
    if (problem := safety.not_a_file(path, missing="missing")) is not None:
        raise DatasetFormatError(problem)
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, EOFError, OSError) as e:
        raise DatasetFormatError(f"{path}: unreadable or truncated array ({e})") from e
    if not isinstance(arr, np.ndarray):
        raise DatasetFormatError(f"{path}: not a single .npy array")
    if arr.dtype != dtype:
        raise DatasetFormatError(f"{path}: dtype {arr.dtype}, expected {np.dtype(dtype).name}")
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape, strict=True)):
        want = tuple("*" if s is None else s for s in shape)
        raise DatasetFormatError(f"{path}: shape {arr.shape}, expected {want}")
    return arr


def _check_offsets(path: Path, off: np.ndarray, total: int) -> None:
    if len(off) == 0 or off[0] != 0 or off[-1] != total or (np.diff(off) < 0).any():
        raise DatasetFormatError(f"{path}: offsets must start at 0, never decrease and end at {total}")


class AssemblyStore:
    """Read-only view of a packed dataset directory; shapes are read lazily from memory maps."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self._hash: str | None = None
        if (problem := safety.not_a_dir(self.root, "dataset directory")) is not None:
            raise DatasetFormatError(problem)
        meta = _load_json(self.root / "meta.json")
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise DatasetFormatError(f"{self.root / 'meta.json'}: not a {FORMAT_NAME} dataset")
        version = meta.get("version")
        if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
            raise DatasetFormatError(f"{self.root}: dataset format version {version!r}; this spaformer reads "
                                     f"version {FORMAT_VERSION} (a newer version needs a newer spaformer)")
        self.meta = meta
        counts = {}
        for key in ("num_shapes", "num_parts", "num_contacts", "points_per_part"):
            value = meta.get(key)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise DatasetFormatError(f"{self.root / 'meta.json'}: {key!r} must be a non-negative "
                                         f"integer, got {value!r}")
            counts[key] = value
        s, n = counts["num_shapes"], counts["points_per_part"]
        r = self.root
        self.part_offsets = np.asarray(_load_npy(r / "part_offsets.npy", np.int64, (s + 1,)))
        total = int(self.part_offsets[-1]) if len(self.part_offsets) else 0
        _check_offsets(r / "part_offsets.npy", self.part_offsets, int(meta["num_parts"]))
        self.points = _load_npy(r / "points.npy", np.float32, (total, n, 3))
        self.poses = _load_npy(r / "poses.npy", np.float32, (total, 7))
        self.sem_ids = _load_npy(r / "sem_ids.npy", np.int32, (total,))
        self.geo_ids = _load_npy(r / "geo_ids.npy", np.int32, (total,))
        self.sym = _load_npy(r / "sym.npy", np.bool_, (total, 3))
        self.contact_offsets = np.asarray(_load_npy(r / "contact_offsets.npy", np.int64, (s + 1,)))
        k = int(meta["num_contacts"])
        _check_offsets(r / "contact_offsets.npy", self.contact_offsets, k)
        self.contacts = _load_npy(r / "contacts.npy", np.float32, (k, 5))
        self.given_orders = None
        if meta.get("has_given_orders"):
            self.given_orders = _load_npy(r / "orders" / "given.npy", np.int64, (total,))
        shapes = _load_json(r / "shapes.json")
        if not isinstance(shapes, list) or len(shapes) != s:
            raise DatasetFormatError(f"{r / 'shapes.json'}: expected a list of {s} shapes")
        for i, e in enumerate(shapes):
            if not isinstance(e, dict) or not all(isinstance(e.get(k), str) for k in ("id", "category")):
                raise DatasetFormatError(f"{r / 'shapes.json'}: entry {i} needs string 'id' and 'category'")
        self._shapes = shapes
        self.shape_ids: list[str] = [str(e["id"]) for e in shapes]
        self.categories: list[str] = [str(e["category"]) for e in shapes]
        self._index = {sid: i for i, sid in enumerate(self.shape_ids)}
        if len(self._index) != s:
            raise DatasetFormatError(f"{r / 'shapes.json'}: shape ids are not unique")
        listed = meta.get("categories")
        if isinstance(listed, list):
            unlisted = [(sid, c) for sid, c in zip(self.shape_ids, self.categories, strict=True) if c not in listed]
            if unlisted:
                raise DatasetFormatError(f"{r / 'shapes.json'}: shape {unlisted[0][0]!r} has category "
                                         f"{unlisted[0][1]!r}, which meta.json's categories do not list")
        self.sem_labels: list[str] = list(meta.get("sem_labels", []))
        n_labels = max(len(self.sem_labels), 1)
        if len(self.sem_ids) and (self.sem_ids.max() >= n_labels or self.sem_ids.min() < 0):
            raise DatasetFormatError(f"{r / 'sem_ids.npy'}: ids outside the label list of meta.json")
        self._check_splits_disjoint()

    def _check_splits_disjoint(self) -> None:
        """Refuse a shape id in two of the train/val/test splits (a test shape trained on, or
        validated on, would score what was learnt by heart). Other split files (subsets a user made,
        e.g. ``test_small``) may overlap anything. Reading the splits also validates them."""
        first: dict[str, str] = {}
        for name in SPLIT_NAMES:
            if not os.path.lexists(self.root / "splits" / f"{name}.txt"):
                continue
            for i in self.split(name):
                sid = self.shape_ids[int(i)]
                if sid in first:
                    splits = self.root / "splits"
                    raise DatasetFormatError(f"{splits / (first[sid] + '.txt')} and {splits / (name + '.txt')} "
                                             f"both list shape id {sid!r}; a shape may be in one of "
                                             f"{', '.join(SPLIT_NAMES)} only")
                first[sid] = name

    def __len__(self) -> int:
        return len(self.shape_ids)

    def content_hash(self) -> str:
        """SHA-256 of every file of the dataset (relative names and bytes, in sorted order): two
        datasets with the same hash hold the same data. Read once and cached on this object."""
        if self._hash is None:
            digest = hashlib.sha256()
            for path in sorted(p for p in self.root.rglob("*") if p.is_file()):
                digest.update(str(path.relative_to(self.root)).encode() + b"\0")
                with open(path, "rb") as f:
                    for chunk in iter(lambda: f.read(1 << 22), b""):
                        digest.update(chunk)
            self._hash = "sha256:" + digest.hexdigest()
        return self._hash

    @property
    def points_per_part(self) -> int:
        return int(self.meta["points_per_part"])

    @property
    def part_counts(self) -> np.ndarray:
        """Parts per shape (S,) int64."""
        return np.diff(self.part_offsets)

    def index_of(self, shape_id: str) -> int:
        try:
            return self._index[shape_id]
        except KeyError:
            raise KeyError(f"{self.root}: no shape with id {shape_id!r}") from None

    def split_names(self) -> list[str]:
        d = self.root / "splits"
        return sorted(p.stem for p in d.glob("*.txt")) if d.is_dir() else []

    def split(self, name: str) -> np.ndarray:
        """Indices (int64) of the shapes of split ``name``, in the file's order."""
        path = self.root / "splits" / f"{name}.txt"
        if not path.is_file():
            if os.path.lexists(path):  # a folder, FIFO, device or broken link: say so, never "no split"
                raise DatasetFormatError(str(safety.not_a_file(path, "split file")))
            raise DatasetFormatError(f"{self.root}: no split {name!r} (has: {', '.join(self.split_names())})")
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as e:
            line_no = path.read_bytes()[: e.start].count(b"\n") + 1
            raise DatasetFormatError(f"{path}:{line_no}: not UTF-8 text (byte {e.object[e.start]:#04x} at offset "
                                     f"{e.start})") from e
        out, first_line = [], {}
        for line_no, line in enumerate(text.splitlines(), 1):
            sid = line.strip()
            if not sid:
                continue
            if sid not in self._index:
                raise DatasetFormatError(f"{path}:{line_no}: unknown shape id {sid!r}")
            if sid in first_line:  # it would be trained on or scored twice
                raise DatasetFormatError(f"{path}:{line_no}: shape id {sid!r} is listed twice (first on line "
                                         f"{first_line[sid]})")
            first_line[sid] = line_no
            out.append(self._index[sid])
        return np.asarray(out, dtype=np.int64)

    def __getitem__(self, idx: int) -> Assembly:
        if not -len(self) <= idx < len(self):
            raise IndexError(f"shape index {idx} out of range for {len(self)} shapes")
        idx = idx % len(self)
        a, b = int(self.part_offsets[idx]), int(self.part_offsets[idx + 1])
        c0, c1 = int(self.contact_offsets[idx]), int(self.contact_offsets[idx + 1])
        entry = self._shapes[idx]
        names = entry.get("part_names")
        asm = Assembly(
            shape_id=self.shape_ids[idx],
            category=self.categories[idx],
            points=np.array(self.points[a:b]),
            poses=np.array(self.poses[a:b]),
            sem_labels=(tuple(self.sem_labels[i] for i in self.sem_ids[a:b]) if self.sem_labels
                        else ("",) * (b - a)),
            geo_ids=np.array(self.geo_ids[a:b]),
            sym=np.array(self.sym[a:b]),
            contacts=np.array(self.contacts[c0:c1]),
            given_order=None if self.given_orders is None else np.array(self.given_orders[a:b]),
            scale=float(entry.get("scale", 1.0)),
            center=np.asarray(entry.get("center", [0.0, 0.0, 0.0]), dtype=np.float32),
            part_names=tuple(names) if names is not None else None,
        )
        try:
            return asm.validate()
        except InvalidAssemblyError as e:
            raise DatasetFormatError(f"{self.root}: {e}") from e


def open_dataset(root: str | os.PathLike) -> AssemblyStore:
    """Open and validate a packed dataset directory."""
    return AssemblyStore(root)


def save_assembly_npz(path: str | os.PathLike, a: Assembly) -> None:
    """Write one record as a pickle-free ``.npz`` (a build cache entry), atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    extra = {"given_order": a.given_order} if a.given_order is not None else {}
    header = {"shape_id": a.shape_id, "category": a.category, "sem_labels": list(a.sem_labels),
              "scale": float(a.scale), "part_names": list(a.part_names) if a.part_names else None}
    with open(tmp, "wb") as f:
        np.savez(f, points=a.points, poses=a.poses, geo_ids=a.geo_ids, sym=a.sym, contacts=a.contacts,
                 center=a.center, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **extra)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_assembly_npz(path: str | os.PathLike) -> Assembly:
    """Read a record written by :func:`save_assembly_npz` (validated)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["header"]).decode())
            names = header.get("part_names")
            return Assembly(
                shape_id=header["shape_id"], category=header["category"], points=z["points"],
                poses=z["poses"], sem_labels=tuple(header["sem_labels"]), geo_ids=z["geo_ids"], sym=z["sym"],
                contacts=z["contacts"], given_order=z["given_order"] if "given_order" in z else None,
                scale=float(header["scale"]), center=z["center"],
                part_names=tuple(names) if names else None,
            ).validate()
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise DatasetFormatError(f"{path}: unreadable build-cache entry ({e})") from e
