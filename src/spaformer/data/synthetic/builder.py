"""Turn generated part meshes into records and write the synthetic dataset.

Determinism: shape k of category c is generated from the random stream ``(seed, c, k, 0)`` and
its points are sampled from ``(seed, c, k, 1 + attempt)``. A build with a flat-pack share
(``SynthConfig.flatpack_share`` > 0) draws every shape, flat-pack or classic, from the stream
``(seed, c, k, 0, 1)`` instead: its first number picks the style (flat-pack when below the share,
for the categories of ``FLATPACK_GENERATORS``), the rest builds the shape, so such a build never
repeats a shape of a build without a share (no shape of the ``full`` test split reappears in a
flat-pack training split). A stretched build (``SynthConfig.stretch`` > 0) draws the shape from
the same streams and then its stretch factors from ``(seed, c, k, 0, 2)``, so it holds stretched
copies of the unstretched build's shapes, in the same splits. Either way a shape's bytes depend
neither on the number of worker processes nor on which other shapes are built. Workers compute
with one torch thread (as the single-process path does), and results are written in shape order.

Contacts: the meshes of joined parts touch or overlap, but a sparse sample can miss a small joint.
A shape whose record has a part without any contact is resampled (same meshes, a fresh sampling
stream) up to ``CONTACT_ATTEMPTS`` times; the attempt with the fewest such parts is kept.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from spaformer.data.record import Assembly, BuildConfig, build_assembly
from spaformer.data.store import SPLIT_NAMES, prepare_output_dir, write_dataset
from spaformer.data.synthetic.categories import (
    CATEGORIES,
    FLATPACK_GENERATORS,
    GENERATORS,
    category_index,
    shape_id,
)
from spaformer.data.synthetic.parts import Part, ambiguous_copies
from spaformer.data.synthetic.presets import SynthConfig
from spaformer.data.synthetic.stretch import stretch_parts
from spaformer.geometry.frames import sample_mesh_points
from spaformer.progress import progress_bar

GENERATOR_VERSION = 1
FLATPACK_VERSION = 1  # recorded in meta.json only for builds with a flat-pack share
FLATPACK_STREAM = 1
STRETCH_STREAM = 2
MAX_PARTS = 20
MIN_PARTS = 2
GENERATE_ATTEMPTS = 100
CONTACT_ATTEMPTS = 4


@dataclass(frozen=True)
class ShapeTask:
    """One shape to build: the ``index``-th shape of ``category`` with ``n_points`` per part;
    ``flatpack_share``, ``stretch``: see :func:`generate_parts`."""

    category: str
    index: int
    seed: int
    n_points: int
    flatpack_share: float = 0.0
    stretch: float = 0.0


def generate_parts(
    category: str, index: int, seed: int = 0, flatpack_share: float = 0.0, stretch: float = 0.0
) -> list[Part]:
    """The part meshes of shape ``index`` of ``category`` (2..20 parts), deterministic in
    (seed, category, index, whether ``flatpack_share`` is 0). A draw outside the part-count range,
    or one that repeats a part whose canonical frame is ambiguous
    (:func:`~spaformer.data.synthetic.parts.ambiguous_copies`: its copies could land in different
    geometric groups), is redrawn from the same stream.

    flatpack_share: 0 (the classic benchmark) or the probability that a shape of a category of
    :data:`FLATPACK_GENERATORS` comes from its flat-pack generator (see the module docstring for
    the streams; the shapes that are flat-pack at one share are flat-pack at every larger share).
    stretch: 0 or the largest |log| of the per-axis factors the parts are then scaled by
    (:mod:`spaformer.data.synthetic.stretch`).
    """
    cat = category_index(category)  # raises ValueError naming an unknown category
    if not 0.0 <= flatpack_share <= 1.0:
        raise ValueError(f"flatpack_share must be in [0, 1], got {flatpack_share}")
    gen = GENERATORS[category]
    if flatpack_share > 0:
        rng = np.random.default_rng([seed, cat, index, 0, FLATPACK_STREAM])
        if rng.random() < flatpack_share and category in FLATPACK_GENERATORS:
            gen = FLATPACK_GENERATORS[category]
    else:
        rng = np.random.default_rng([seed, cat, index, 0])
    for _ in range(GENERATE_ATTEMPTS):
        parts = gen(rng)
        if MIN_PARTS <= len(parts) <= MAX_PARTS and not ambiguous_copies(parts):
            if stretch > 0:
                parts = stretch_parts(parts, np.random.default_rng([seed, cat, index, 0, STRETCH_STREAM]), stretch)
            return parts
    raise RuntimeError(
        f"the {category} generator gave no shape of {MIN_PARTS}..{MAX_PARTS} parts in "
        f"{GENERATE_ATTEMPTS} draws (shape {index}, seed {seed})"
    )


def isolated_parts(asm: Assembly) -> int:
    """Number of parts of a record without any contact."""
    touched = np.zeros(asm.num_parts, dtype=bool)
    touched[asm.contacts[:, 0].astype(np.int64)] = True
    return int((~touched).sum())


def build_shape(task: ShapeTask) -> Assembly:
    """The record of one synthetic shape (see the module docstring for the contact retries)."""
    parts = generate_parts(task.category, task.index, task.seed, task.flatpack_share, task.stretch)
    return parts_to_record(parts, task)


def parts_to_record(parts: list[Part], task: ShapeTask) -> Assembly:
    """The record of the part meshes of ``task``'s shape: sampled from the task's streams and built
    by :func:`~spaformer.data.record.build_assembly`, resampled while a part has no contact."""
    sid = shape_id(task.category, task.index)
    labels = [p.label for p in parts]
    config = BuildConfig(n_points=task.n_points, max_parts=MAX_PARTS)
    cat = category_index(task.category)
    best, best_isolated = None, len(parts) + 1
    for attempt in range(CONTACT_ATTEMPTS):
        rng = np.random.default_rng([task.seed, cat, task.index, 1 + attempt])
        points = [
            sample_mesh_points(
                p.mesh.vertices,
                p.mesh.faces,
                task.n_points,
                rng,
                oversample=4,
                name=f"shape {sid!r} part {i} ({p.label})",
            )
            for i, p in enumerate(parts)
        ]
        asm = build_assembly(points, shape_id=sid, category=task.category, sem_labels=labels, config=config)
        iso = isolated_parts(asm)
        if iso < best_isolated:
            best, best_isolated = asm, iso
        if iso == 0:
            break
    return best


def shape_tasks(config: SynthConfig) -> list[ShapeTask]:
    """All shapes of a config, grouped by category in canonical order."""
    counts = config.category_counts()
    return [
        ShapeTask(c, k, config.seed, config.points_per_part, config.flatpack_share, config.stretch)
        for c in CATEGORIES
        if c in counts
        for k in range(counts[c])
    ]


def assign_splits(
    tasks: Sequence[ShapeTask], seed: int, fractions: tuple[float, float, float]
) -> dict[str, list[str]]:
    """Deterministic train/val/test shape ids, stratified by category.

    Split sizes are cumulative roundings over the categories in order (so each category is split
    by ``fractions`` to within one shape and the whole set exactly); within a category, shapes are
    dealt to splits in the order of a permutation seeded by (seed, category).
    """
    by_cat: dict[str, list[ShapeTask]] = {}
    for t in tasks:
        by_cat.setdefault(t.category, []).append(t)
    cum_val, cum_test = fractions[1], fractions[2]
    out: dict[str, list[str]] = {name: [] for name in SPLIT_NAMES}
    seen = 0
    for cat in CATEGORIES:
        members = by_cat.get(cat, [])
        if not members:
            continue
        n = len(members)
        n_val = _round(cum_val * (seen + n)) - _round(cum_val * seen)
        n_test = _round(cum_test * (seen + n)) - _round(cum_test * seen)
        n_val = min(n_val, n)
        n_test = min(n_test, n - n_val)
        seen += n
        perm = np.random.default_rng([seed, category_index(cat), 1 << 20]).permutation(n)
        ids = [shape_id(cat, members[i].index) for i in perm]
        out["test"] += sorted(ids[:n_test])
        out["val"] += sorted(ids[n_test : n_test + n_val])
        out["train"] += sorted(ids[n_test + n_val :])
    return out


def _round(x: float) -> int:
    return int(np.floor(x + 0.5 + 1e-9))


@contextmanager
def _one_torch_thread() -> Iterator[None]:
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _init_worker() -> None:
    torch.set_num_threads(1)


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def iter_shapes(tasks: Sequence[ShapeTask], workers: int = 1) -> Iterator[Assembly]:
    """Records of ``tasks`` in order, built by ``workers`` processes (1: in this process)."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(tasks) <= 1:
        with _one_torch_thread():
            for t in tasks:
                yield build_shape(t)
        return
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    chunk = max(1, min(16, len(tasks) // (workers * 8)))
    with ctx.Pool(workers, initializer=_init_worker) as pool:
        yield from pool.imap(build_shape, tasks, chunksize=chunk)


def build_synthetic_dataset(
    config: SynthConfig,
    out_dir: str | os.PathLike,
    *,
    workers: int | None = None,
    overwrite: bool = False,
    progress: bool = True,
    on_shape: Callable[[Assembly], None] | None = None,
) -> Path:
    """Generate ``config``'s shapes and write them as a packed dataset at ``out_dir`` (atomic).

    workers: processes (default: all cores). Raises DatasetExistsError / PermissionError before
    building anything when ``out_dir`` cannot be written. Returns the dataset path.
    """
    prepare_output_dir(out_dir, overwrite)  # fail fast, before minutes of work
    n_workers = default_workers() if workers is None else workers
    if n_workers < 1:
        raise ValueError(f"workers must be >= 1, got {n_workers}")
    tasks = shape_tasks(config)
    splits = assign_splits(tasks, config.seed, config.split_fractions)
    source = {
        "generator": "spaformer.data.synthetic",
        "generator_version": GENERATOR_VERSION,
        "config": config.to_json(),
        "shapes_per_category": config.category_counts(),
    }
    if config.flatpack_share > 0:
        source["flatpack_version"] = FLATPACK_VERSION
    shapes = iter_shapes(tasks, n_workers)
    bars: list[tqdm] = []  # made at the first shape, once the worker processes exist (no fork under threads)

    def _step(a: Assembly) -> None:
        if not bars:
            bars.append(
                progress_bar(total=len(tasks), desc=f"synth {config.name}", unit="shape", disable=not progress)
            )
        bars[0].update(1)
        if on_shape is not None:
            on_shape(a)

    try:
        return write_dataset(out_dir, shapes, splits, source=source, overwrite=overwrite, on_shape=_step)
    finally:
        for bar in bars:
            bar.close()
        shapes.close()
