"""Machinery shared by the importers: errors, mesh reading, legacy pickles, records from posed
sources, and the resumable parallel build driver.

Four parts, each used by at least two importers:

- **Mesh reading** (PartNet, mesh folders): :func:`load_mesh` reads one file through trimesh (a
  scene is flattened with its node transforms), :func:`sample_part_points` samples one part made of
  several meshes.
- **Legacy pickles** (DGL, SPAFormer HDF5): :func:`load_pickled_npy` / :func:`load_pickle` read a
  pickle only when the user passed ``--trust-pickle``, and then through an unpickler that admits
  nothing but numpy arrays, numbers and containers.
- **Records from posed sources** (DGL, SPAFormer HDF5): :func:`record_from_source` turns a source's
  own part points, poses, groups, flags and contact matrix into an :class:`Assembly` without
  re-canonicalising (the source's frames are kept).
- **The build driver** (PartNet, mesh folders, any importer with one job per shape):
  :func:`run_build` builds shapes in a process pool, caches each one in ``<out>.work/`` so that a
  killed build resumes, drops and reports bad shapes, and writes the dataset atomically.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import io
import json
import multiprocessing
import os
import pickle
import re
import shutil
import zlib
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from spaformer import safety
from spaformer.data import groups as groups_mod
from spaformer.data.loader import renumber_first_appearance
from spaformer.data.record import Assembly, InvalidAssemblyError, validate_order
from spaformer.data.store import (
    SPLIT_NAMES,
    DatasetExistsError,
    load_assembly_npz,
    prepare_output_dir,
    save_assembly_npz,
    write_dataset,
)
from spaformer.geometry.frames import sample_mesh_points
from spaformer.geometry.rotation import apply_pose

REPORT_NAME = "import_report.json"
MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
# Exceptions that mean "this shape's input is bad": the shape is dropped and reported. Anything
# else is a bug and stops the build (the cache is kept, so the build resumes after the fix).
SHAPE_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, KeyError, LookupError)


class SourceFormatError(ValueError):
    """An input file of an importer is missing, unreadable or malformed (the message names it)."""


class MeshReadError(SourceFormatError):
    """A mesh file cannot be read or holds no usable triangles."""


class TooManyPartsError(InvalidAssemblyError):
    """A shape has more parts than the build's part limit."""


class NoShapesBuiltError(ValueError):
    """Every shape of the input was dropped; nothing was written."""


class UntrustedPickleError(SourceFormatError):
    """A legacy file is a pickle and ``--trust-pickle`` was not given."""


# ----------------------------------------------------------------------------------------------
# Mesh reading


def load_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh file -> (vertices (V, 3) float64, faces (F, 3) int64), in the file's frame.

    Any format trimesh reads (OBJ, STL, PLY, OFF, GLB/glTF). A scene (GLB, multi-object OBJ) is
    flattened: every geometry is moved by its node's transform and the triangles are concatenated.
    Raises MeshReadError naming the file for a missing, unreadable, empty, non-triangle or
    non-finite mesh.
    """
    import trimesh

    path = Path(path)
    if (problem := safety.not_a_file(path, "mesh file")) is not None:
        raise MeshReadError(problem)
    try:
        loaded = trimesh.load(str(path), process=False)
    except ImportError as e:  # trimesh's fallback parsers need optional packages
        raise MeshReadError(
            f"{path}: unreadable mesh (not parseable as {path.suffix}; trimesh's fallback "
            f"parser needs the optional package {e.name!r})"
        ) from e
    except Exception as e:  # trimesh raises many types for a corrupt file; all mean "unreadable"
        raise MeshReadError(f"{path}: unreadable mesh ({type(e).__name__}: {e})") from e
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise MeshReadError(f"{path}: the mesh is empty (the file holds no geometry)")
        loaded = loaded.to_geometry()
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshReadError(f"{path}: not a triangle mesh (read as {type(loaded).__name__})")
    verts = np.asarray(loaded.vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    if len(verts) == 0 or len(faces) == 0:
        raise MeshReadError(f"{path}: the mesh is empty ({len(verts)} vertices, {len(faces)} triangles)")
    if not np.isfinite(verts).all():
        raise MeshReadError(
            f"{path}: {int((~np.isfinite(verts)).any(axis=1).sum())} vertices are NaN or infinite"
        )
    if faces.min() < 0 or faces.max() >= len(verts):
        raise MeshReadError(f"{path}: a triangle refers to a vertex that does not exist")
    return verts, faces


def merge_meshes(meshes: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate meshes [(V_k, 3), (F_k, 3)] into one (vertices, faces), re-indexing the faces."""
    verts, faces, base = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def sample_part_points(
    mesh_paths: Sequence[Path], n_points: int, rng: np.random.Generator, name: str
) -> np.ndarray:
    """``n_points`` surface points (n, 3) float64 of one part made of the meshes ``mesh_paths``.

    Area-weighted sampling over all the part's triangles, then farthest point sampling
    (:func:`sample_mesh_points`). Raises MeshReadError / DegenerateGeometryError (a zero-area part)
    naming ``name`` and the files.
    """
    if not mesh_paths:
        raise MeshReadError(f"{name}: has no mesh files")
    verts, faces = merge_meshes([load_mesh(p) for p in mesh_paths])
    files = ", ".join(str(p) for p in mesh_paths[:3]) + (", ..." if len(mesh_paths) > 3 else "")
    return sample_mesh_points(verts, faces, n_points, rng, name=f"{name} ({files})")


def shape_rng(seed: int, shape_id: str) -> np.random.Generator:
    """The random generator of one shape: fixed by the build seed and the shape id alone."""
    return np.random.default_rng([seed, zlib.crc32(shape_id.encode())])


def is_utf8_name(name: str | os.PathLike) -> bool:
    """Whether a file or folder name (as Python decodes it from the OS) is valid UTF-8 text; a name
    that is not holds lone surrogates (PEP 383) and cannot be written to JSON, a report or a terminal."""
    try:
        os.fspath(name).encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def printable_name(name: str | os.PathLike) -> str:
    """A path or name for messages and reports: its bytes as UTF-8, undecodable bytes as ``\\xff``."""
    return os.fsencode(name).decode("utf-8", "backslashreplace")


def natural_key(name: str) -> tuple:
    """Sort key that orders embedded numbers by value: ``part2`` < ``part10``."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


# ----------------------------------------------------------------------------------------------
# Legacy pickles


class _NumpyOnlyUnpickler(pickle.Unpickler):
    """Unpickles numpy arrays, numpy scalars and plain containers; refuses every other global."""

    _ALLOWED = {
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.numeric", "_frombuffer"),
        ("_codecs", "encode"),
        ("collections", "OrderedDict"),
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in self._ALLOWED:
            raise pickle.UnpicklingError(
                f"refusing to load {module}.{name} (only numpy arrays and plain containers are allowed)"
            )
        if module.startswith("numpy.core"):  # numpy 1.x pickles; numpy 2 moved the module
            with contextlib.suppress(ImportError):
                return getattr(importlib.import_module("numpy._core" + module[len("numpy.core") :]), name)
        return getattr(importlib.import_module(module), name)


def _unpickle(data: bytes, path: Path) -> Any:
    try:
        return _NumpyOnlyUnpickler(io.BytesIO(data), encoding="latin1").load()
    except Exception as e:  # a corrupt or hostile pickle: report, never execute
        raise SourceFormatError(f"{path}: cannot unpickle ({type(e).__name__}: {e})") from e


def _untrusted(path: Path, what: str) -> UntrustedPickleError:
    return UntrustedPickleError(
        f"{path}: {what} is a Python pickle (the legacy format stores it so); "
        f"pass --trust-pickle to read it if you trust where the file came from"
    )


def load_pickled_npy(path: str | os.PathLike, trust_pickle: bool, what: str = "this .npy file") -> Any:
    """The object stored in a pickled ``.npy`` file (e.g. DGL's per-shape dict), or a plain array.

    Plain (non-object) arrays are read without pickle. An object array needs ``trust_pickle``
    (else UntrustedPickleError naming the file and the flag) and is then unpickled by a
    numpy-only unpickler. A 0-d object array is unwrapped (``.item()``).
    """
    path = Path(path)
    if (problem := safety.not_a_file(path)) is not None:
        raise SourceFormatError(problem)
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape, _, dtype = read_header(f)
        except ValueError as e:
            raise SourceFormatError(f"{path}: not a .npy file ({e})") from e
        if not dtype.hasobject:
            safety.check_npy_size(path)  # a forged header: refused before allocating what it claims
            f.seek(0)
            return np.load(f, allow_pickle=False)
        if not trust_pickle:
            raise _untrusted(path, what)
        obj = _unpickle(f.read(), path)
    if isinstance(obj, np.ndarray) and obj.dtype.hasobject and obj.shape == () == shape:
        return obj.item()
    return obj


def load_pickle(path: str | os.PathLike, trust_pickle: bool, what: str = "this file") -> Any:
    """A plain pickle file (e.g. SPAFormer's id -> row map); needs ``trust_pickle`` (numpy-only)."""
    path = Path(path)
    if (problem := safety.not_a_file(path)) is not None:
        raise SourceFormatError(problem)
    if not trust_pickle:
        raise _untrusted(path, what)
    return _unpickle(path.read_bytes(), path)


def load_id_list(path: str | os.PathLike) -> list[str]:
    """A split list ``.npy`` of shape ids (integers or strings), read without pickle -> ids as str."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as e:
        if "allow_pickle" in str(e):
            raise SourceFormatError(
                f"{path}: the id list is a pickled object array; expected integer or string ids"
            ) from e
        raise SourceFormatError(f"{path}: not a readable .npy array ({e})") from e
    except OSError as e:
        raise SourceFormatError(f"{path}: cannot read ({e})") from e
    if arr.ndim != 1 or not (np.issubdtype(arr.dtype, np.integer) or arr.dtype.kind == "U" or arr.size == 0):
        raise SourceFormatError(
            f"{path}: expected a 1-D array of integer or string shape ids, got {arr.dtype} {arr.shape}"
        )
    ids = [str(v) for v in arr.tolist()]
    for sid in ids:  # ids name files (<id>_level<L>.npy, order files): they must not leave the folder
        if not sid or "/" in sid or "\\" in sid or sid in (".", "..") or "\0" in sid:
            raise SourceFormatError(f"{path}: shape id {sid!r} is not a plain file name (it would name a "
                                    f"file outside the input folder)")
    return ids


def collect_splits(
    lists: Iterable[tuple[str, str, Path, Callable[[], list[str]]]],
) -> tuple[dict[str, list[str]], dict[str, str]]:
    """Merge split lists ``(category, split, path, read ids)`` -> ({split: ids}, {id: category}).

    Ids keep their file order; an id in two lists is a SourceFormatError naming both files.
    """
    splits: dict[str, list[str]] = {s: [] for s in SPLIT_NAMES}
    cat_of: dict[str, str] = {}
    where: dict[str, str] = {}
    for cat, split, path, read in lists:
        for sid in read():
            if sid in where:
                raise SourceFormatError(f"{path}: shape {sid} is also listed in {where[sid]}")
            where[sid] = path.name
            cat_of[sid] = cat
            splits[split].append(sid)
    return splits, cat_of


# ----------------------------------------------------------------------------------------------
# Records from posed sources (their own frames kept)

RECOMPUTABLE = ("groups", "sym", "contacts")


def parse_recompute(text: str | None) -> frozenset[str]:
    """``"groups,contacts"`` -> frozenset; raises ValueError naming an unknown field."""
    if not text:
        return frozenset()
    fields = {t.strip() for t in text.split(",") if t.strip()}
    unknown = sorted(fields - set(RECOMPUTABLE))
    if unknown:
        raise ValueError(f"--recompute: unknown field {unknown[0]!r}; choose from {', '.join(RECOMPUTABLE)}")
    return frozenset(fields)


def contacts_from_matrix(matrix: np.ndarray, name: str) -> np.ndarray:
    """The published (P, P, 4) ``[flag, x, y, z]`` contact matrix -> our (K, 5) rows ``[i, j, x, y, z]``.

    Row (i, j) exists where the flag is 1 and i != j (the point is part i's, in i's frame); rows
    are sorted by (i, j). The diagonal is ignored (the published code never sets it).
    """
    m = np.asarray(matrix, dtype=np.float64)
    flags = m[..., 0]
    if not np.isfinite(m).all():
        raise SourceFormatError(f"{name}: the contact matrix has NaN or infinite values")
    if not np.isin(flags, (0.0, 1.0)).all():
        raise SourceFormatError(f"{name}: contact flags must be 0 or 1, got {sorted(set(flags.ravel()))[:5]}")
    flags = flags.astype(bool)
    np.fill_diagonal(flags, False)
    ii, jj = np.nonzero(flags)
    rows = np.concatenate([np.stack([ii, jj], axis=1), m[ii, jj, 1:]], axis=1)
    return rows.astype(np.float32).reshape(-1, 5)


def record_from_source(
    *,
    shape_id: str,
    category: str,
    part_pcs: np.ndarray,
    part_poses: np.ndarray,
    sem_labels: Sequence[str],
    geo_ids: np.ndarray,
    sym: np.ndarray,
    contact_matrix: np.ndarray | None,
    given_order: np.ndarray | None = None,
    recompute: frozenset[str] = frozenset(),
    name: str,
) -> Assembly:
    """An Assembly from a source that already has part frames and poses (DGL, SPAFormer HDF5).

    part_pcs: (P, N, 3) points in each part's own frame; part_poses: (P, 7) ``[t, q(wxyz)]`` with
    ``x = R(q) p + t`` (the source's normalised shape frame, kept: scale 1, centre 0); geo_ids (P,);
    sym (P, 3) 0/1 flags; contact_matrix (P, P, 4) or None (then ``recompute`` must hold
    "contacts"). Quaternions are normalised and flipped to ``qw >= 0`` (the same rotation); group
    ids are renumbered 0..M-1 by first appearance (the same partition). Fields in ``recompute``
    are computed from the points as :func:`build_assembly` would. ``name`` names the source in
    errors.
    """
    pcs = np.asarray(part_pcs)
    if pcs.ndim != 3 or pcs.shape[2] != 3 or pcs.shape[0] == 0:
        raise SourceFormatError(f"{name}: part_pcs must have shape (P, N, 3) with P >= 1, got {pcs.shape}")
    p = pcs.shape[0]
    expect = {"part_poses": (part_poses, (p, 7)), "geo_part_ids": (geo_ids, (p,)), "sym": (sym, (p, 3))}
    for key, (arr, shape) in expect.items():
        if np.asarray(arr).shape != shape:
            raise SourceFormatError(
                f"{name}: {key} must have shape {shape} for {p} parts, got {np.asarray(arr).shape}"
            )
    if not np.isfinite(pcs).all():
        raise SourceFormatError(f"{name}: part_pcs has NaN or infinite values")
    poses = np.asarray(part_poses, dtype=np.float64)
    if not np.isfinite(poses).all():
        raise SourceFormatError(f"{name}: part_poses has NaN or infinite values")
    q = poses[:, 3:]
    norms = np.linalg.norm(q, axis=1)
    if np.abs(norms - 1).max() > 1e-2:
        raise SourceFormatError(
            f"{name}: pose quaternions must have unit norm (worst {norms.min():.4f} .. {norms.max():.4f})"
        )
    q = q / norms[:, None]
    q = np.where(q[:, :1] < 0, -q, q)
    poses32 = np.concatenate([poses[:, :3], q], axis=1).astype(np.float32)
    points = pcs.astype(np.float32)
    sym_arr = np.asarray(sym, dtype=np.float64)
    if not np.isin(sym_arr, (0.0, 1.0)).all():
        raise SourceFormatError(f"{name}: sym flags must be 0 or 1")
    groups = renumber_first_appearance(np.asarray(geo_ids)).astype(np.int32)
    labels = tuple(sem_labels)
    if len(labels) != p:
        raise SourceFormatError(f"{name}: {len(labels)} part labels for {p} parts")
    extents = -np.sort(-np.ptp(points.astype(np.float64), axis=1), axis=1)
    if "groups" in recompute:
        groups = groups_mod.geometric_groups(extents, labels if any(labels) else None)
    sym_flags = sym_arr.astype(bool)
    if "sym" in recompute:
        sym_flags = groups_mod.reflection_flags(points)
    if "contacts" in recompute:
        assembled = apply_pose(torch.from_numpy(poses32).double(), torch.from_numpy(points).double())
        contacts = groups_mod.contact_rows(points, assembled.numpy())
    elif contact_matrix is None:
        raise SourceFormatError(f"{name}: no contact matrix (pass --recompute contacts to compute contacts)")
    else:
        cm = np.asarray(contact_matrix)
        if cm.shape != (p, p, 4):
            raise SourceFormatError(f"{name}: the contact matrix must have shape {(p, p, 4)}, got {cm.shape}")
        contacts = contacts_from_matrix(cm, name)
    order = None
    if given_order is not None:
        order = validate_order(given_order, p, f"{name} order")
    try:
        return Assembly(
            shape_id=shape_id,
            category=category,
            points=points,
            poses=poses32,
            sem_labels=labels,
            geo_ids=groups.astype(np.int32),
            sym=sym_flags,
            contacts=contacts,
            given_order=order,
        ).validate()
    except InvalidAssemblyError as e:
        raise SourceFormatError(f"{name}: {e}") from e


# ----------------------------------------------------------------------------------------------
# Reports and writing


@dataclass(frozen=True)
class Drop:
    """A shape left out of a build: its id, category, the error's type and message."""

    shape_id: str
    category: str
    kind: str
    reason: str

    def to_json(self) -> dict[str, str]:
        return {
            "shape_id": self.shape_id,
            "category": self.category,
            "kind": self.kind,
            "reason": self.reason,
        }


def drop_of(shape_id: str, category: str, error: BaseException) -> Drop:
    msg = str(error.args[0]) if isinstance(error, KeyError) and error.args else str(error)
    return Drop(shape_id, category, type(error).__name__, msg)


@dataclass
class ImportResult:
    """What an import produced: the dataset path, kept shape ids and per-category counts, drops."""

    out_dir: Path
    kept: list[str]
    kept_by_category: dict[str, int]
    dropped: list[Drop]
    notes: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """A short human-readable summary (printed by the CLI)."""
        total = len(self.kept) + len(self.dropped)
        lines = [f"built {len(self.kept)} of {total} shapes into {self.out_dir}"]
        cats = ", ".join(f"{c} {n}" for c, n in sorted(self.kept_by_category.items()))
        if cats:
            lines.append(f"  per category: {cats}")
        if self.dropped:
            kinds = Counter(d.kind for d in self.dropped)
            kind_text = ", ".join(f"{n} {k}" for k, n in kinds.most_common())
            lines.append(f"  dropped {len(self.dropped)}: {kind_text}")
            for d in self.dropped[:5]:
                lines.append(f"    {d.shape_id}: {d.reason}")
            if len(self.dropped) > 5:
                lines.append(f"    ... ({len(self.dropped) - 5} more in {self.out_dir / REPORT_NAME})")
        for key, value in self.notes.items():
            if isinstance(value, list | tuple):
                if value:
                    head = ", ".join(str(v) for v in value[:5])
                    lines.append(f"  {key}: {len(value)} ({head}{', ...' if len(value) > 5 else ''})")
            else:
                lines.append(f"  {key}: {value}")
        return "\n".join(lines)


def report_json(
    importer: str,
    kept_ids: Sequence[str],
    kept_by_category: Mapping[str, int],
    dropped: Sequence[Drop],
    notes: Mapping[str, Any],
) -> dict[str, Any]:
    """The JSON report of an import (deterministic: no times, no host names)."""
    return {
        "importer": importer,
        "num_kept": len(kept_ids),
        "kept_by_category": dict(sorted(kept_by_category.items())),
        "num_dropped": len(dropped),
        "dropped_by_kind": dict(sorted(Counter(d.kind for d in dropped).items())),
        "dropped": [d.to_json() for d in dropped],
        "notes": dict(notes),
    }


def no_shapes_error(source: str, dropped: Sequence[Drop]) -> NoShapesBuiltError:
    if not dropped:
        return NoShapesBuiltError(f"{source}: found no shapes to import")
    if len(dropped) == 1:
        return NoShapesBuiltError(dropped[0].reason)
    head = "; ".join(d.reason for d in dropped[:3])
    return NoShapesBuiltError(f"{source}: every shape was dropped ({len(dropped)}), e.g. {head}")


def write_import(
    out_dir: Path,
    records: Callable[[], Iterator[Assembly]],
    kept: Sequence[tuple[str, str]],
    splits: Mapping[str, Sequence[str]],
    dropped: Sequence[Drop],
    *,
    importer: str,
    source: Mapping[str, Any],
    notes: Mapping[str, Any],
    overwrite: bool,
    progress: bool = True,
) -> ImportResult:
    """Write the kept records and the report (``import_report.json``) as one atomic dataset.

    records: yields the records of ``kept`` ((shape id, category) in dataset order); ``splits``
    may name dropped shapes: they are filtered out here. Raises NoShapesBuiltError when nothing
    is kept (nothing is written then).
    """
    if not kept:
        raise no_shapes_error(str(source.get("root", importer)), dropped)
    kept_ids = {sid for sid, _ in kept}
    kept_splits = {name: [s for s in members if s in kept_ids] for name, members in splits.items()}
    by_cat = dict(Counter(cat for _, cat in kept))
    report = report_json(importer, [s for s, _ in kept], by_cat, dropped, notes)
    meta_source = {
        "importer": importer,
        **source,
        "num_dropped": len(dropped),
        "dropped_by_kind": report["dropped_by_kind"],
    }
    bar = tqdm(total=len(kept), desc=f"{importer}: writing", unit="shape", disable=None if progress else True)
    try:
        path = write_dataset(
            out_dir,
            records(),
            kept_splits,
            source=meta_source,
            overwrite=overwrite,
            on_shape=lambda _: bar.update(1),
            extra_files={REPORT_NAME: (json.dumps(report, indent=1) + "\n").encode()},
        )
    finally:
        bar.close()
    return ImportResult(Path(path), [s for s, _ in kept], by_cat, list(dropped), dict(notes))


def write_records(
    out_dir: Path,
    records: Sequence[Assembly],
    splits: Mapping[str, Sequence[str]],
    dropped: Sequence[Drop],
    *,
    importer: str,
    source: Mapping[str, Any],
    overwrite: bool,
    progress: bool,
) -> ImportResult:
    """:func:`write_import` for records already in memory (the DGL and SPAFormer importers)."""
    return write_import(
        Path(out_dir),
        lambda: iter(records),
        [(r.shape_id, r.category) for r in records],
        splits,
        dropped,
        importer=importer,
        source=source,
        notes={},
        overwrite=overwrite,
        progress=progress,
    )


# ----------------------------------------------------------------------------------------------
# The resumable build driver


@dataclass(frozen=True)
class ShapeJob:
    """One shape to build: its id, category, the input paths that fingerprint it, and a payload.

    inputs: files or directories whose names, sizes and modification times identify the input
    (directories: the files directly inside); a cached result is reused only while they are
    unchanged. args: importer-specific, picklable arguments of the build function.
    """

    shape_id: str
    category: str
    inputs: tuple[str, ...]
    args: Mapping[str, Any]


@dataclass(frozen=True)
class BuildSettings:
    """How to run a build: output directory, worker processes, overwrite, keep the work dir."""

    out_dir: Path
    workers: int = 1
    overwrite: bool = False
    keep_work: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        safety.check_parallelism(self.workers, "--workers")


def work_dir_of(out_dir: Path) -> Path:
    """The build cache directory next to the output: ``<out>.work/``."""
    out_dir = Path(out_dir)
    return out_dir.with_name(out_dir.name + ".work")


def cache_key(shape_id: str) -> str:
    """A file-name-safe key of a shape id, unique per id (readable prefix + hash)."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", shape_id)[:80]
    return f"{safe}-{hashlib.sha1(shape_id.encode('utf-8', 'surrogateescape')).hexdigest()[:10]}"


def fingerprint(inputs: Sequence[str]) -> str:
    """A digest of the names, sizes and modification times of ``inputs`` (see :class:`ShapeJob`)."""
    items = []
    for raw in inputs:
        path = Path(raw)
        if path.is_dir():
            for entry in sorted(os.scandir(path), key=lambda e: e.name):
                if entry.is_file():
                    st = entry.stat()
                    items.append(f"{raw}/{entry.name}:{st.st_size}:{st.st_mtime_ns}")
        elif path.is_file():
            st = path.stat()
            items.append(f"{raw}:{st.st_size}:{st.st_mtime_ns}")
        else:
            items.append(f"{raw}:missing")
    return hashlib.sha1("\n".join(items).encode("utf-8", "surrogateescape")).hexdigest()  # any file name


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w") as f:
        json.dump(obj, f, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


@contextlib.contextmanager
def _single_thread() -> Iterator[None]:
    """Run torch on one thread (as pool workers do), so results do not depend on --workers."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _worker_init() -> None:
    torch.set_num_threads(1)


def _run_job(
    build_fn: Callable[[ShapeJob], Assembly], job: ShapeJob, shapes_dir: str
) -> tuple[str, Drop | None]:
    """Build one shape and cache the outcome (record + marker, or drop marker) in ``shapes_dir``."""
    key = cache_key(job.shape_id)
    d = Path(shapes_dir)
    fp = fingerprint(job.inputs)
    try:
        record = build_fn(job)
    except SHAPE_ERRORS as e:
        drop = drop_of(job.shape_id, job.category, e)
        marker = {"shape_id": job.shape_id, "fingerprint": fp, "drop": drop.to_json()}
        _write_json_atomic(d / f"{key}.json", marker)
        return job.shape_id, drop
    save_assembly_npz(d / f"{key}.npz", record)
    _write_json_atomic(d / f"{key}.json", {"shape_id": job.shape_id, "fingerprint": fp, "drop": None})
    return job.shape_id, None


def _cached_outcome(job: ShapeJob, shapes_dir: Path) -> tuple[bool, Drop | None]:
    """(found, drop) of a job's cache entry; found only if it is complete and its inputs unchanged."""
    key = cache_key(job.shape_id)
    marker = shapes_dir / f"{key}.json"
    if not marker.is_file():
        return False, None
    try:
        entry = json.loads(marker.read_text())
    except (OSError, json.JSONDecodeError):
        return False, None
    if entry.get("shape_id") != job.shape_id or entry.get("fingerprint") != fingerprint(job.inputs):
        return False, None
    if entry.get("drop") is not None:
        d = entry["drop"]
        return True, Drop(d["shape_id"], d["category"], d["kind"], d["reason"])
    return (shapes_dir / f"{key}.npz").is_file(), None


def _open_work_dir(work: Path, params: Mapping[str, Any]) -> Path:
    """Create or reuse the work directory; refuse one made with other build parameters."""
    shapes = work / "shapes"
    params_path = work / "params.json"
    params_json = json.loads(json.dumps(params, sort_keys=True))
    if params_path.is_file():
        try:
            old = json.loads(params_path.read_text())
        except json.JSONDecodeError:
            old = None
        if old != params_json:
            old = old if isinstance(old, dict) else {}
            diff = sorted(k for k in set(params_json) | set(old) if old.get(k) != params_json.get(k))
            raise DatasetExistsError(
                f"{work}: build cache of an earlier build with other parameters "
                f"({', '.join(diff) or 'unreadable params.json'}); delete it to start "
                f"over"
            )
    shapes.mkdir(parents=True, exist_ok=True)
    if not params_path.is_file():
        _write_json_atomic(params_path, params_json)
    for stale in shapes.glob("*.part"):
        stale.unlink()
    return shapes


def run_build(
    jobs: Sequence[ShapeJob],
    build_fn: Callable[[ShapeJob], Assembly],
    *,
    importer: str,
    params: Mapping[str, Any],
    splits: Mapping[str, Sequence[str]] | Callable[[Sequence[tuple[str, str]]], Mapping[str, Sequence[str]]],
    settings: BuildSettings,
    pre_dropped: Sequence[Drop] = (),
    notes: Mapping[str, Any] | None = None,
) -> ImportResult:
    """Build every job (in parallel, resumable) and write the kept shapes as one dataset.

    build_fn: a module-level function ``job -> Assembly`` (it runs in worker processes); a
    SHAPE_ERRORS exception drops the shape (reported), any other stops the build. Each outcome
    is cached in ``<out>.work/shapes/`` as it completes, so a killed build reruns only the
    missing shapes and writes the same bytes. ``params`` (the build parameters, also stored in
    meta.json) must match the cache's. ``splits``: split name -> ids, or a function of the kept
    (id, category) pairs that returns them. The dataset is written in job order; the work dir is
    removed after success unless ``settings.keep_work``.
    """
    out = Path(settings.out_dir)
    prepare_output_dir(out, settings.overwrite)  # fail before any work if out exists
    ids = [j.shape_id for j in jobs]
    if len(set(ids)) != len(ids):
        dup = next(s for s in ids if ids.count(s) > 1)
        raise ValueError(f"{importer}: shape id {dup!r} appears twice in the input")
    work = work_dir_of(out)
    shapes_dir = _open_work_dir(work, {"importer": importer, **params})
    outcomes: dict[str, Drop | None] = {}
    todo = []
    for job in jobs:
        found, drop = _cached_outcome(job, shapes_dir)
        if found:
            outcomes[job.shape_id] = drop
        else:
            todo.append(job)
    bar = tqdm(
        total=len(jobs),
        initial=len(outcomes),
        desc=f"{importer}: building",
        unit="shape",
        disable=None if settings.progress else True,
    )
    try:
        if settings.workers == 1 or len(todo) <= 1:
            with _single_thread():
                for job in todo:
                    sid, drop = _run_job(build_fn, job, str(shapes_dir))
                    outcomes[sid] = drop
                    bar.update(1)
        else:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(
                min(settings.workers, len(todo)), mp_context=ctx, initializer=_worker_init
            ) as pool:
                pending = {pool.submit(_run_job, build_fn, job, str(shapes_dir)) for job in todo}
                try:
                    while pending:
                        done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                        for fut in done:
                            sid, drop = fut.result()
                            outcomes[sid] = drop
                            bar.update(1)
                except BaseException:
                    for fut in pending:
                        fut.cancel()
                    raise
    finally:
        bar.close()
    dropped = list(pre_dropped) + [outcomes[j.shape_id] for j in jobs if outcomes[j.shape_id] is not None]
    kept = [(j.shape_id, j.category) for j in jobs if outcomes[j.shape_id] is None]
    if not kept:
        shutil.rmtree(work, ignore_errors=True)
        raise no_shapes_error(str(params.get("root", importer)), dropped)

    def records() -> Iterator[Assembly]:
        for sid, _ in kept:
            yield load_assembly_npz(shapes_dir / f"{cache_key(sid)}.npz")

    split_map = splits(kept) if callable(splits) else splits
    result = write_import(
        out,
        records,
        kept,
        split_map,
        dropped,
        importer=importer,
        source=params,
        notes=dict(notes or {}),
        overwrite=settings.overwrite,
        progress=settings.progress,
    )
    if not settings.keep_work:
        shutil.rmtree(work, ignore_errors=True)
    return result
