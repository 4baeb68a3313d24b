"""``spaformer data synth | info | show | sheet``: build the synthetic benchmark, inspect and picture
any packed dataset.

- ``synth``: build a preset (``tiny``, ``quickstart``, ``full``) or a custom size into a directory.
- ``info``: counts per category and split, part-count histogram, group and contact statistics.
- ``show``: one shape's assembled parts as a PNG, one colour per part, several views.
- ``sheet``: a contact sheet PNG of the first shapes of every category.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from spaformer.cli.options import SYNTH_PRESETS, add_no_progress, points_per_part, seed

if TYPE_CHECKING:  # the data code (torch, scipy) loads when a command runs, not for --help
    from spaformer.data.store import AssemblyStore

DEFAULT_VIEWS = "20,-60;20,30;75,-90"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "synth",
        help="build the built-in synthetic benchmark (a preset or a custom size)",
        description="Build the procedural benchmark of 21 categories into a packed dataset directory. "
        "A custom size is the preset with the given overrides.",
    )
    p.add_argument(
        "--preset", default="quickstart", help=f"one of {', '.join(SYNTH_PRESETS)} (default: quickstart)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: $SPAFORMER_DATA or ./data/synthetic-quickstart for the "
        "quickstart preset, ./data/synthetic-PRESET otherwise)",
    )
    p.add_argument("--seed", type=seed, default=None, help="dataset seed (default: the preset's, 0)")
    p.add_argument("--shapes", type=int, default=None, help="total number of shapes (default: the preset's)")
    p.add_argument("--categories", default=None, help="comma-separated categories (default: all 21)")
    p.add_argument("--points", type=points_per_part, default=None, help="points per part (default: the preset's)")
    p.add_argument(
        "--flatpack-share",
        type=float,
        default=None,
        help="share (0..1) of Chair, Table, StorageFurniture and Bed shapes built with flat-pack "
        "decompositions (default: the preset's; 0 except for the flatpack preset)",
    )
    p.add_argument(
        "--stretch",
        type=float,
        default=None,
        metavar="S",
        help="scale every shape by a random factor per axis, log-uniform in [-S, S] (e.g. 0.35: "
        "x0.70..x1.42), keeping the longer horizontal side along x (default: 0, none; "
        "docs/synthetic.md)",
    )
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    add_no_progress(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no statistics")
    p.set_defaults(func=run_synth)

    p = subparsers.add_parser(
        "info",
        help="statistics of a packed dataset",
        description="Counts per category and split, part-count histogram, geometric "
        "group and contact statistics of a packed dataset directory.",
    )
    p.add_argument("dir", type=Path, help="dataset directory")
    p.set_defaults(func=run_info)

    p = subparsers.add_parser(
        "show",
        help="render one shape's assembled parts to a PNG",
        description="Render one shape's parts in their assembled pose, one colour per "
        "part, from several views.",
    )
    p.add_argument("dir", type=Path, help="dataset directory")
    p.add_argument("--shape", required=True,
                   help="shape id (e.g. chair_000003), or #N for the N-th shape of the dataset (from 0); "
                        "a number that is no shape id is read as an index, and the output says so")
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")
    p.add_argument(
        "--views",
        default=DEFAULT_VIEWS,
        help=f"views as 'elev,azim;elev,azim;...' in degrees (default: {DEFAULT_VIEWS})",
    )
    p.set_defaults(func=run_show)

    p = subparsers.add_parser(
        "sheet",
        help="contact sheet PNG of a few shapes of every category",
        description="Render the first shapes of every category of a dataset, one panel each, into one PNG.",
    )
    p.add_argument("dir", type=Path, help="dataset directory")
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")
    p.add_argument("--per-category", type=int, default=4, help="shapes per category (default: 4)")
    p.add_argument("--columns", type=int, default=8, help="panels per row (default: 8)")
    p.add_argument("--categories", default=None, help="comma-separated categories (default: all present)")
    p.set_defaults(func=run_sheet)


def _open(path: Path) -> AssemblyStore:
    """Open a dataset; a format error comes out as one line naming the directory."""
    from spaformer.data.store import DatasetFormatError, open_dataset

    try:
        return open_dataset(path)
    except DatasetFormatError as e:
        raise DatasetFormatError(" ".join(str(e).split())) from e


def run_synth(args: argparse.Namespace) -> int:
    from spaformer.data.synthetic.builder import build_synthetic_dataset, default_workers
    from spaformer.data.synthetic.presets import configure, default_dataset_dir
    from spaformer.data.synthetic.stats import dataset_statistics, format_statistics

    config = configure(
        args.preset,
        shapes=args.shapes,
        categories=args.categories,
        points=args.points,
        seed=args.seed,
        flatpack_share=args.flatpack_share,
        stretch=args.stretch,
    )
    out = args.out
    if out is None:
        out = (
            default_dataset_dir()
            if args.preset == "quickstart"
            else Path("data") / f"synthetic-{args.preset}"
        )
    workers = default_workers() if args.workers is None else args.workers
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    from spaformer.safety import check_parallelism

    check_parallelism(workers, "--workers")
    start = time.perf_counter()
    path = build_synthetic_dataset(
        config, out, workers=workers, overwrite=args.overwrite, progress=not (args.quiet or args.no_progress)
    )
    elapsed = time.perf_counter() - start
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    stretch = f", stretched by up to x{math.exp(config.stretch):.2f} per axis" if config.stretch > 0 else ""
    print(
        f"wrote {path}: {config.num_shapes} shapes ({config.name} preset, seed {config.seed}, "
        f"{config.points_per_part} points per part{stretch}) in {elapsed:.1f} s with {workers} workers, "
        f"{size / 2**20:.1f} MiB"
    )
    if not args.quiet:
        print()
        print(format_statistics(dataset_statistics(_open(path))))
    return 0


def run_info(args: argparse.Namespace) -> int:
    from spaformer.data.synthetic.stats import dataset_statistics, format_statistics

    store = _open(args.dir)
    print(format_statistics(dataset_statistics(store)))
    return 0


def resolve_shape(store: AssemblyStore, text: str) -> tuple[int, str]:
    """``--shape``: a shape id first; ``#N`` (or a number that is no id) is the N-th shape (negative
    from the end). Returns ``(index, how)``, ``how`` saying which reading was used."""
    text = text.strip()
    if not text.startswith("#"):
        try:
            return store.index_of(text), f"id {text!r}"
        except KeyError:
            pass
    number = text[1:] if text.startswith("#") else text
    if not number.lstrip("-").isdigit():
        raise KeyError(f"--shape {text}: {store.root} has no shape with this id (give an id or #N for an index)")
    idx = int(number)
    if not -len(store) <= idx < len(store):
        raise ValueError(f"--shape {text}: index out of range for the {len(store)} shapes of {store.root}")
    how = f"index {idx}" + ("" if text.startswith("#") else f" (no shape has id {text!r}; #{idx} says index)")
    return idx % len(store), how


def parse_views(text: str) -> tuple[tuple[float, float], ...]:
    """'elev,azim;elev,azim' -> ((elev, azim), ...); ValueError naming the bad view."""
    views = []
    for item in text.split(";"):
        if not item.strip():
            continue
        try:
            elev, azim = (float(v) for v in item.split(","))
        except ValueError:
            raise ValueError(f"--views: {item.strip()!r} is not 'elev,azim' in degrees") from None
        views.append((elev, azim))
    if not views:
        raise ValueError(f"--views: no view in {text!r}")
    return tuple(views)


def run_show(args: argparse.Namespace) -> int:
    from spaformer.viz.render import render_assembly

    store = _open(args.dir)
    views = parse_views(args.views)
    idx, how = resolve_shape(store, args.shape)
    asm = store[idx]
    title = f"{asm.shape_id} ({asm.category}, {asm.num_parts} parts)"
    path = render_assembly(asm.assembled_points(), args.out, views=views, title=title)
    print(f"wrote {path}: {title}; --shape read as {how}")
    return 0


def run_sheet(args: argparse.Namespace) -> int:
    from spaformer.data.synthetic.categories import parse_categories
    from spaformer.viz.render import contact_sheet

    store = _open(args.dir)
    if args.per_category < 1:
        raise ValueError(f"--per-category must be >= 1, got {args.per_category}")
    present = sorted(set(store.categories))
    wanted = parse_categories(args.categories) if args.categories else None
    cats = [c for c in (wanted or present) if c in present]
    missing = [c for c in (wanted or ()) if c not in present]
    if missing:
        raise ValueError(f"{store.root} has no shapes of category {missing[0]!r} (has: {', '.join(present)})")
    items = []
    for cat in cats:
        idx = [i for i, c in enumerate(store.categories) if c == cat][: args.per_category]
        for i in idx:
            a = store[i]
            items.append((f"{a.shape_id} ({a.num_parts})", a.assembled_points()))
    path = contact_sheet(items, args.out, columns=args.columns)
    print(f"wrote {path}: {len(items)} shapes of {len(cats)} categories")
    return 0
