"""``spaformer data shapeassembly``: ShapeAssembly programs -> a dataset of PartNet part layouts."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from spaformer import safety
from spaformer.cli.options import DEFAULT_MAX_PARTS, SHAPEASSEMBLY_CATEGORIES, add_no_progress, points_per_part

REPORT_NAME = "report.json"  # mirrors spaformer.data.importers.shapeassembly.importer.REPORT_NAME


def _categories(text: str) -> tuple[str, ...]:
    cats = SHAPEASSEMBLY_CATEGORIES
    aliases = {k: k for k in cats} | {v.lower(): k for k, v in cats.items()}
    out = []
    for word in (w.strip().lower() for w in text.split(",") if w.strip()):
        if word not in aliases:
            raise argparse.ArgumentTypeError(f"unknown category {word!r} (known: {', '.join(cats)})")
        out.append(aliases[word])
    if not out:
        raise argparse.ArgumentTypeError("no category given")
    return tuple(dict.fromkeys(out))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "shapeassembly",
        help="import ShapeAssembly programs (PartNet chairs, tables, storage) as cuboid-part assemblies",
        description="Execute ShapeAssembly programs and import their leaf cuboids as box parts. Writes "
                    f"the dataset and {REPORT_NAME} (dropped programs and why, counts, part histograms) "
                    "in --out.",
    )
    p.add_argument("programs_dir", type=Path, metavar="PROGRAMS_DIR",
                   help="folder with chair/, table/, storage/ of <anno_id>.txt (the repository's code/data)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output dataset directory")
    p.add_argument("--splits", type=Path, metavar="SPLITS_DIR",
                   help="ShapeAssembly's data_splits folder (train/val); "
                        "default: PROGRAMS_DIR/../data_splits")
    p.add_argument("--partnet-splits", type=Path, metavar="STATS_DIR",
                   help="PartNet's stats/ (or stats/train_val_test_split/) folder: official train/val/test "
                        "splits by anno_id, instead of ShapeAssembly's")
    p.add_argument("--categories", type=_categories, default=tuple(SHAPEASSEMBLY_CATEGORIES),
                   help="comma-separated subset of chair,table,storage (default: all)")
    p.add_argument("--points", type=points_per_part, default=1000, help="points per part (default 1000)")
    p.add_argument("--max-parts", type=int, default=DEFAULT_MAX_PARTS,
                   help=f"drop shapes with more parts (default {DEFAULT_MAX_PARTS})")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="only the first N programs (by anno_id) of each category that are in a split")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--bevel", type=float, default=0.0, metavar="W",
                   help="chamfer the box edges by W (program units; at most 1/4 of the smallest side)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    add_no_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spaformer.data.importers.shapeassembly.importer import ImportConfig, import_shapeassembly
    from spaformer.progress import progress_bar

    config = ImportConfig(categories=args.categories, n_points=args.points, max_parts=args.max_parts,
                          bevel=args.bevel, limit=args.limit, workers=args.workers)
    splits_dir = args.splits
    if args.partnet_splits is not None and splits_dir is not None:
        raise ValueError("give --splits or --partnet-splits, not both")
    if args.partnet_splits is None and splits_dir is None:
        splits_dir = args.programs_dir / ".." / "data_splits"
        if (problem := safety.not_a_dir(splits_dir)) is not None:
            raise FileNotFoundError(f"no --splits or --partnet-splits given and the default {problem}")
    bar = progress_bar(desc="shapeassembly", unit="program", disable=args.no_progress)
    start = time.perf_counter()
    try:
        result = import_shapeassembly(
            args.programs_dir, args.out, config=config, partnet_splits=args.partnet_splits,
            splits_dir=None if args.partnet_splits else splits_dir, overwrite=args.overwrite,
            on_done=lambda _o: bar.update(1), total_hint=lambda n: setattr(bar, "total", n) or bar.refresh())
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    total = result.report["total"]
    dropped = ", ".join(f"{k} {v}" for k, v in total["dropped"].items()) or "none"
    print(f"{total['programs']} programs: {total['imported']} imported ({total['parts_imported']} parts), "
          f"dropped: {dropped}; splits {result.report['splits']}; {elapsed:.1f} s", flush=True)
    if result.out_dir is None:
        print(f"spaformer data shapeassembly: error: no program could be imported into {args.out}",
              file=sys.stderr)
        return 1
    print(f"wrote {result.out_dir} (report: {result.out_dir / REPORT_NAME})")
    return 0
