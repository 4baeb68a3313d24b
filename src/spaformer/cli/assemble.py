"""``spaformer assemble [CHECKPOINT] PARTS... --out DIR``: assemble your own parts (see
:mod:`spaformer.engine.assemble` for the frames and docs/assemble.md for the files written).
Without CHECKPOINT the default shipped weights assemble them."""

from __future__ import annotations

import argparse
from pathlib import Path

from spaformer import safety
from spaformer.cli.options import add_device, seed
from spaformer.engine.weights import DEFAULT_WEIGHTS  # light: no torch


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "assemble",
        help="assemble part files (meshes or point clouds, any pose) with a trained checkpoint",
        description="Predict each part's pose with a trained model and write poses.json, the assembled "
                    "cloud (PLY) / meshes (GLB), pictures and an interactive viewer page into --out.",
    )
    p.add_argument("inputs", nargs="+", metavar="[CHECKPOINT] PARTS",
                   help="optionally first a checkpoint directory, run directory or its checkpoint.json, or the "
                        f"name of shipped weights (spaformer weights lists them; default: {DEFAULT_WEIGHTS}); then "
                        "the part files: .obj .stl .ply .off .glb .gltf meshes, .npy (N, 3) / .xyz / .ply point "
                        "clouds")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--order", metavar="MODE",
                   help="assembly order: predicted (the checkpoint's order predictor; the default when it has "
                        "one), input (the parts as given; the default otherwise), refine (re-order by the "
                        "training pattern of a first assembly, and again), a pattern such as diagonal (with "
                        "--gt), or part indices into PARTS like 3,1,0,2 (step k assembles part order[k])")
    g.add_argument("--order-file", type=Path,
                   help="a text file holding the order (part indices separated by commas or spaces)")
    p.add_argument("--order-search", type=int, default=1, metavar="K",
                   help="assemble with the K most likely predicted orders and keep the assembly with the best "
                        "self-consistency (contact coverage minus interpenetration); costs K assemblies")
    p.add_argument("--out", type=Path, required=True, help="output directory (written atomically)")
    p.add_argument("--points", type=int, default=None,
                   help="points per part (default: the checkpoint's training data)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the surface sampling of meshes")
    p.add_argument("--gt", action="store_true",
                   help="the parts are given in their assembled pose: also score each part against it")
    add_device(p)
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out directory")
    p.set_defaults(func=run)


def split_checkpoint(inputs: list[str], default: str = DEFAULT_WEIGHTS) -> tuple[str, list[str]]:
    """(checkpoint, part files) of the positional arguments: the first is a part file when its suffix
    is a part format (``engine.assemble.PART_EXTENSIONS``), and then every argument is one and the
    checkpoint is ``default``; otherwise the first names the checkpoint (a directory, a
    checkpoint.json, a shipped name; anything else is refused by the checkpoint reader, naming it).
    ValueError when a checkpoint comes with no part files."""
    from spaformer.engine.assemble import PART_EXTENSIONS

    if Path(inputs[0]).suffix.lower() in PART_EXTENSIONS:
        return default, list(inputs)
    if len(inputs) == 1:
        raise ValueError(f"no part files given after the checkpoint {inputs[0]!r}")
    return inputs[0], list(inputs[1:])


def run(args: argparse.Namespace) -> int:
    from spaformer.data.store import check_output_not_over_inputs
    from spaformer.engine.assemble import load, parse_order, read_part

    args.checkpoint, args.parts = split_checkpoint(args.inputs)
    out: Path = args.out
    check_output_not_over_inputs(out, [args.checkpoint, args.order_file, *args.parts])
    if out.exists() and not args.overwrite:
        raise FileExistsError(f"{out}: already exists (pass --overwrite to replace it)")
    n = len(args.parts)
    order: str | None = None
    if args.order is not None:
        order = args.order
    elif args.order_file is not None:
        if (problem := safety.not_a_file(args.order_file, "order file")) is not None:
            raise FileNotFoundError(problem)
        order = ",".join(map(str, parse_order(args.order_file.read_text(), n, str(args.order_file)).tolist()))
    assembler = load(args.checkpoint, n_points=args.points, device=args.device)
    if n > assembler.max_parts:
        raise ValueError(f"{n} parts given; this model assembles at most {assembler.max_parts}")
    parts = [read_part(f) for f in args.parts]
    if order is None and assembler.order_warning:
        print(assembler.order_warning)
    result = assembler.assemble(parts, order, seed=args.seed, ground_truth=args.gt, search=args.order_search)
    print(f"order ({result.order_source}): {','.join(map(str, result.order.tolist()))}")
    result.save(out, overwrite=args.overwrite)
    pa = result.part_accuracy
    print(f"assembled {n} part{'' if n == 1 else 's'} ({assembler.n_points} points each)"
          + (f", part accuracy {100 * pa:.1f}%" if pa is not None else "") + f" -> {out}")
    print(f"viewer: {out / 'viewer.html'}")
    return 0
