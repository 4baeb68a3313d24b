"""``spaformer data partnet | import-dgl | import-spaformer | meshes``: real data into the packed format.

Thin wrappers: each parses its flags into the importer's config dataclass, runs it and prints its
summary. Bad input raises an exception that names the file and the problem (printed on one line
by ``spaformer``); nothing is written then.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

from spaformer.cli.options import (
    DEFAULT_MAX_PARTS,
    DEFAULT_POINTS_PER_PART,
    add_no_progress,
    comma_list,
    points_per_part,
    seed,
)

if TYPE_CHECKING:  # the importers (torch, scipy, trimesh) load when a command runs, not for --help
    from spaformer.data.importers.common import BuildSettings


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _add_build_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="output dataset directory")
    p.add_argument(
        "--points", type=points_per_part, default=DEFAULT_POINTS_PER_PART, help="points per part (default 1000)"
    )
    p.add_argument(
        "--max-parts", type=int, default=DEFAULT_MAX_PARTS, help="drop shapes with more parts (default 20)"
    )
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="sampling seed (each shape's generator is fixed by it and the shape id)",
    )
    p.add_argument(
        "--workers", type=int, default=_default_workers(), help="worker processes (default: all cores)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    p.add_argument(
        "--keep-work",
        action="store_true",
        help="keep the per-shape build cache OUT.work/ after a successful build",
    )
    add_no_progress(p)


def _settings(args: argparse.Namespace) -> BuildSettings:
    from spaformer.data.importers.common import BuildSettings

    return BuildSettings(
        out_dir=args.out,
        workers=args.workers,
        overwrite=args.overwrite,
        keep_work=args.keep_work,
        progress=not args.no_progress,
    )


def _partnet(args: argparse.Namespace) -> int:
    from spaformer.data.importers.partnet import DEFAULT_CATEGORIES, PartNetConfig, import_partnet
    from spaformer.data.store import check_output_not_over_inputs

    check_output_not_over_inputs(args.out, [args.root, args.stats])
    config = PartNetConfig(
        root=args.root,
        stats=args.stats,
        categories=tuple(args.categories) if args.categories else DEFAULT_CATEGORIES,
        n_points=args.points,
        max_parts=args.max_parts,
        seed=args.seed,
        keep_unsplit=args.keep_unsplit,
    )
    print(import_partnet(config, _settings(args)).summary())
    return 0


def _meshes(args: argparse.Namespace) -> int:
    from spaformer.data.importers.meshes import MeshFolderConfig, import_meshes, parse_split_ratios
    from spaformer.data.store import check_output_not_over_inputs

    check_output_not_over_inputs(args.out, [args.root])
    ratios = parse_split_ratios(args.split_ratios) if args.split_ratios else None
    config = MeshFolderConfig(
        root=args.root,
        category=args.category,
        n_points=args.points,
        max_parts=args.max_parts,
        seed=args.seed,
        split_ratios=ratios,
    )
    print(import_meshes(config, _settings(args)).summary())
    return 0


def _dgl(args: argparse.Namespace) -> int:
    from spaformer.data.importers.dgl import DGLConfig, import_dgl
    from spaformer.data.store import check_output_not_over_inputs

    check_output_not_over_inputs(args.out, [args.root])
    config = DGLConfig(
        root=args.root,
        trust_pickle=args.trust_pickle,
        max_parts=args.max_parts,
        recompute=_recompute(args.recompute),
        level=args.level,
    )
    print(import_dgl(config, args.out, overwrite=args.overwrite, progress=not args.no_progress).summary())
    return 0


def _spaformer(args: argparse.Namespace) -> int:
    from spaformer.data.importers.spaformer_h5 import SpaformerH5Config, import_spaformer_h5
    from spaformer.data.store import check_output_not_over_inputs

    check_output_not_over_inputs(args.out, [args.h5, args.splits, args.orders, args.index])
    config = SpaformerH5Config(
        h5=args.h5,
        splits=args.splits,
        orders=args.orders,
        index=args.index,
        trust_pickle=args.trust_pickle,
        max_parts=args.max_parts,
        recompute=_recompute(args.recompute),
    )
    result = import_spaformer_h5(config, args.out, overwrite=args.overwrite, progress=not args.no_progress)
    print(result.summary())
    return 0


def _recompute(text: str) -> tuple[str, ...]:
    from spaformer.data.importers.common import parse_recompute

    return parse_recompute(text)


def _add_legacy_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="output dataset directory")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="read the legacy format's pickled files (only numpy arrays are admitted)",
    )
    p.add_argument(
        "--max-parts", type=int, default=DEFAULT_MAX_PARTS, help="drop shapes with more parts (default 20)"
    )
    p.add_argument(
        "--recompute",
        default="",
        metavar="FIELDS",
        help="comma-separated fields to recompute instead of keeping the source's: groups, sym, contacts",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    add_no_progress(p)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "partnet",
        help="build PartNet-Assembly from raw PartNet",
        description="Build PartNet-Assembly from raw PartNet (data_v0/<anno_id>/result_after_merging.json + "
        "objs/): level-3 parts (level 1 for Bag, Bowl, Hat, Laptop, Mug), sampled points, "
        "canonical frames, groups, contacts, official splits. Resumable: a killed build "
        "continues from OUT.work/.",
    )
    p.add_argument(
        "root", type=Path, metavar="PARTNET_ROOT", help="folder of <anno_id>/ folders (or of data_v0/)"
    )
    p.add_argument(
        "--stats",
        required=True,
        type=Path,
        metavar="STATS_DIR",
        help="PartNet's stats/ folder (after_merging_label_ids/, train_val_test_split/)",
    )
    p.add_argument("--categories", type=comma_list, metavar="CAT[,CAT...]",
                   help="comma-separated categories to build, e.g. Chair,Table (default: the 21)")
    p.add_argument(
        "--keep-unsplit",
        action="store_true",
        help="keep shapes that are in no official split (in no split of the output)",
    )
    _add_build_flags(p)
    p.set_defaults(func=_partnet)

    p = subparsers.add_parser(
        "meshes",
        help="build a dataset from folders of part meshes",
        description="One folder per object, one mesh file per part (OBJ, STL, PLY, OFF, GLB/glTF), parts "
        "in their assembled pose; optional order.txt per object. Category: --category or the "
        "object folder's parent folder name. Splits: all in test, or --split-ratios.",
    )
    p.add_argument("root", type=Path, metavar="DIR",
                   help="folder of object folders (or of category folders of object folders)")
    p.add_argument("--category", help="category of every object (default: the parent folder's name)")
    p.add_argument(
        "--split-ratios",
        metavar="TRAIN,VAL,TEST",
        help="split each category deterministically, e.g. 70,10,20 (default: all in test)",
    )
    _add_build_flags(p)
    p.set_defaults(func=_meshes)

    p = subparsers.add_parser(
        "import-dgl",
        help="import the published DGL prepared data (per-shape .npy dicts)",
        description="Import DIR/<Cat>.{train,val,test}.npy, DIR/shape_data/<id>_level<L>.npy (pickled "
        "dicts: needs --trust-pickle) and DIR/contact_points/. Keeps the source's frames, "
        "poses, groups, flags and contacts.",
    )
    p.add_argument("root", type=Path, metavar="DIR",
                   help="the DGL data folder (<Cat>.<split>.npy, shape_data/, contact_points/)")
    p.add_argument(
        "--level",
        type=int,
        help="PartNet level of the files (default: 1 for Bag, Bowl, Hat, Laptop, Mug, else 3)",
    )
    _add_legacy_flags(p)
    p.set_defaults(func=_dgl)

    p = subparsers.add_parser(
        "import-spaformer",
        help="import the published SPAFormer HDF5 (shapes_all.hdf5)",
        description="Import shapes_all.hdf5 with its row index (index_2_shape_ids.npy, or the pickle "
        "shape_ids_2_index.pkl with --trust-pickle), split lists and order files. Keeps "
        "the source's frames, poses, groups, flags, contacts and orders.",
    )
    p.add_argument("h5", type=Path, metavar="H5", help="the published shapes_all.hdf5")
    p.add_argument(
        "--splits", required=True, type=Path, metavar="DIR", help="folder of <Cat>.<split>.npy lists"
    )
    p.add_argument("--orders", type=Path, metavar="DIR", help="folder of <id>_level<L>.txt order files")
    p.add_argument(
        "--index",
        type=Path,
        metavar="FILE",
        help="row index: index_2_shape_ids.npy or shape_ids_2_index.pkl (default: next to H5)",
    )
    _add_legacy_flags(p)
    p.set_defaults(func=_spaformer)
