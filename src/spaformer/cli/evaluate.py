"""``spaformer evaluate``: score a trivial predictor or a trained checkpoint on a dataset split.

    spaformer evaluate --predictor identity|gt|noisy-gt:SIGMA|mean-pose DATASET [options]
    spaformer evaluate CHECKPOINT [DATASET | --data DATASET] [options]

CHECKPOINT is a run or checkpoint directory or the name of shipped weights (``spaformer weights``).
Prints the metric table (overall, by part count, per category) and writes ``metrics.md`` and
``metrics.json`` (with per-shape records) into ``--out DIR``; for a checkpoint the default is next
to it, ``<run>/eval/<split>/`` (for shipped weights ``runs/eval/<name>/<split>/`` in the current
directory: never inside the installed package), and the default dataset and order are the ones it
was trained on. ``--save-poses`` adds ``poses.json``: every shape's predicted poses, in the on-disk
part order.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from spaformer.cli.options import (
    DEFAULT_EVAL_BATCH_SIZE,
    DEFAULT_ORDER,
    ORDER_PATTERNS,
    PREDICTOR_NAMES,
    add_device,
    add_no_progress,
    add_overwrite,
    comma_list,
    seed,
)

POSES_NAME = "poses.json"
REPORT_FILES = ("metrics.md", "metrics.json", POSES_NAME, "renders")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate", help="score a trivial predictor or a checkpoint on a dataset split",
        description="Score predicted poses on a dataset split with the metric protocol of docs/metrics.md: "
                    "SCD (x1000), PA, CA, SR, rotation error and translation RMSE, overall, by part count "
                    "and per category. Give either --predictor and DATASET, or CHECKPOINT (a run or checkpoint "
                    "directory, or the name of shipped weights: spaformer weights lists them) and optionally "
                    "DATASET (default: the data it was trained on).",
    )
    p.add_argument("paths", nargs="+", metavar="CHECKPOINT_OR_DATASET",
                   help="with --predictor: DATASET; otherwise CHECKPOINT (a run or checkpoint directory, or "
                        "shipped weights such as quickstart) and optionally DATASET")
    p.add_argument("--data", metavar="DATASET", help="dataset directory (instead of the second path)")
    p.add_argument("--predictor", metavar="SPEC", help=f"a trivial predictor: {' | '.join(PREDICTOR_NAMES)}")
    p.add_argument("--fit", metavar="DATASET[:SPLIT]",
                   help="mean-pose only: the dataset (and split, default train) it is fitted on "
                        "(default: the train split of DATASET)")
    p.add_argument("--split", default="test", help="dataset split to score (default: test)")
    p.add_argument("--categories", "--category", type=comma_list, metavar="CAT[,CAT...]",
                   help="score only these categories (comma-separated)")
    p.add_argument("--min-parts", type=int, metavar="N", help="score only shapes with at least N parts")
    p.add_argument("--max-parts", type=int, metavar="N", help="score only shapes with at most N parts")
    p.add_argument("--order", metavar="MODE",
                   help=f"assembly order: a pattern from the ground truth ({', '.join(ORDER_PATTERNS)}; default: a "
                        f"checkpoint's training order, else {DEFAULT_ORDER}), or predicted (the checkpoint's "
                        f"order predictor), input (each shape's stored part order) or refine (re-order by the "
                        f"training pattern of a first assembly); the modes also report Kendall tau and exact "
                        f"match against the training pattern")
    p.add_argument("--order-search", type=int, default=1, metavar="K",
                   help="with a checkpoint's order predictor: assemble each shape with its K most likely orders "
                        "and keep the most self-consistent assembly (no ground truth used)")
    p.add_argument("--order-file", metavar="FILE",
                   help="explicit orders: one 'SHAPE_ID 3,1,0,2' line per shape (indices into its stored parts)")
    p.add_argument("--paper-compat", action="store_true",
                   help="reproduce the published code's metric quirks (see docs/metrics.md)")
    p.add_argument("--batch-size", type=int, default=DEFAULT_EVAL_BATCH_SIZE, help="shapes per batch")
    p.add_argument("--out", metavar="DIR", help="write metrics.md and metrics.json into DIR (default for a "
                                                "checkpoint: <run>/eval/<split>; for shipped weights: "
                                                "runs/eval/<name>/<split>)")
    add_overwrite(p, "the report files in an existing --out directory")
    p.add_argument("--save-poses", action="store_true",
                   help=f"also write {POSES_NAME}: each shape's predicted poses [tx,ty,tz,qw,qx,qy,qz] in the "
                        f"on-disk part order")
    p.add_argument("--seed", type=seed, default=0, help="seed of noisy-gt and of the matching's point subset")
    p.add_argument("--match-points", type=int, default=100,
                   help="points per part for the matching cost; 0 = all points (default 100)")
    p.add_argument("--jobs", type=int, default=1, help="batches scored at once, in threads (default 1)")
    p.add_argument("--workers", type=int, default=1, help="KD-tree threads per batch (-1: all cores)")
    add_device(p, "a checkpoint")
    add_no_progress(p)
    p.add_argument("--render", type=int, metavar="N", default=0,
                   help="with --out: also write prediction-vs-GT PNGs and viewer pages of the N best and "
                        "N worst shapes by part accuracy into OUT/renders")
    p.set_defaults(func=run)


def _check_args(args: argparse.Namespace, paths: list[str]) -> None:
    """Argument errors that need no file read: one line each, naming the flag."""
    if args.predictor is not None and len(paths) != 1:
        raise ValueError(f"with --predictor give only DATASET, got {len(paths)} paths: {' '.join(paths)}")
    if args.predictor is None and len(paths) > 2:
        raise ValueError(f"give either --predictor SPEC DATASET or CHECKPOINT [DATASET] (got {len(paths)} paths)")
    if args.batch_size < 1:
        raise ValueError(f"--batch-size must be >= 1, got {args.batch_size}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.render < 0:
        raise ValueError(f"--render needs N >= 1, got --render {args.render}")
    if (args.render or args.save_poses) and not args.out and args.predictor is not None:
        flag = "--render" if args.render else "--save-poses"
        raise ValueError(f"{flag} with --predictor needs --out DIR (a trivial predictor has no default report "
                         f"directory)")
    if args.match_points < 0:
        raise ValueError(f"--match-points must be >= 0, got {args.match_points}")
    if args.order is not None and args.order_file is not None:
        raise ValueError("give either --order or --order-file, not both")
    if args.fit and (args.predictor or "").strip() != "mean-pose":
        raise ValueError("--fit is for --predictor mean-pose only")
    for flag, value in (("--min-parts", args.min_parts), ("--max-parts", args.max_parts)):
        if value is not None and value < 1:
            raise ValueError(f"{flag} must be >= 1, got {value}")
    if args.min_parts is not None and args.max_parts is not None and args.min_parts > args.max_parts:
        raise ValueError(f"--min-parts {args.min_parts} is above --max-parts {args.max_parts}")


def check_report_dir(out: Path, overwrite: bool) -> None:
    """Refuse to replace an earlier report in ``out`` unless ``overwrite`` (other files are left alone)."""
    if out.is_file():
        raise FileExistsError(f"--out {out}: is a file, not a directory")
    there = [f for f in REPORT_FILES if (out / f).exists()]
    if there and not overwrite:
        raise FileExistsError(f"--out {out}: already holds a report ({', '.join(there)}); pass --overwrite to "
                              f"replace it or choose another --out")


def _mean_pose(args: argparse.Namespace, store: Any, order: str) -> Any:
    """The mean-pose predictor fitted on ``--fit DATASET[:SPLIT]`` (default: the evaluated set's train split)."""
    from spaformer.data.store import open_dataset
    from spaformer.scoring.predictors import MeanPose

    if args.fit:
        path, sep, split = args.fit.rpartition(":")
        if not sep or not path or "/" in split:  # no split given (or a path with a colon)
            path, split = args.fit, "train"
        fit_store = open_dataset(path)
    else:
        fit_store, split = store, "train"
    if split not in fit_store.split_names():
        where = "--fit" if args.fit else "--predictor mean-pose"
        raise ValueError(f"{where}: {fit_store.root} has no {split!r} split to fit the mean poses on (has: "
                         f"{', '.join(fit_store.split_names()) or 'none'}); give --fit DATASET[:SPLIT], e.g. "
                         f"the training set it should be compared with")
    return MeanPose.fit(fit_store, split, order, args.seed)


class PoseRecorder:
    """Wraps a predictor and keeps every shape's predicted poses, in the on-disk part order.

    A batch's slot k of shape i holds on-disk part ``batch.orders[k]``; the recorded ``(P, 7)``
    array of a shape has row j = the pose predicted for its on-disk part j (part frame -> the
    dataset's normalised object frame, ``[tx, ty, tz, qw, qx, qy, qz]``).
    """

    def __init__(self, predict: Any):
        self.predict = predict
        self.shapes: dict[int, tuple[str, str, list[list[float]]]] = {}
        self.__name__ = getattr(predict, "__name__", type(predict).__name__)

    def __call__(self, batch: Any) -> Any:
        import numpy as np

        out = self.predict(batch)
        poses = out.detach().float().cpu().numpy()
        orders = batch.orders.cpu().numpy()
        for i, (index, sl) in enumerate(zip(batch.indices.tolist(), batch.shape_slices, strict=True)):
            seq, order = poses[sl], orders[sl]
            disk = np.empty_like(seq)
            disk[order] = seq
            self.shapes[index] = (batch.shape_ids[i], batch.categories[i], disk.round(6).tolist())
        return out

    def write(self, path: Path, meta: dict[str, Any]) -> Path:
        shapes = [{"index": k, "shape_id": sid, "category": cat, "poses": poses}
                  for k, (sid, cat, poses) in sorted(self.shapes.items())]
        doc = {"format": "spaformer-predicted-poses", "version": 1,
               "pose": "[tx, ty, tz, qw, qx, qy, qz]: x_object = R(q) @ x_part + t, part points as stored in "
                       "the dataset (canonical frame), object in the dataset's normalised frame",
               "part_order": "on-disk (row j is the dataset's part j of the shape)",
               **{k: meta[k] for k in ("predictor", "dataset", "split", "order", "seed") if k in meta},
               "shapes": shapes}
        path.write_text(json.dumps(doc, indent=1) + "\n")
        return path


def run(args: argparse.Namespace) -> int:
    from spaformer.data.store import open_dataset
    from spaformer.engine.evaluator import evaluate_dataset
    from spaformer.scoring.metrics import MetricConfig
    from spaformer.scoring.predictors import parse_predictor

    paths = list(args.paths) + ([args.data] if args.data else [])
    _check_args(args, paths)
    if args.out:
        check_report_dir(Path(args.out), args.overwrite)
    info: dict[str, Any] = {}
    inputs = None  # how a checkpoint's model reads its parts (a trivial predictor reads them all)
    if args.predictor is not None:
        from spaformer.engine.ordering import evaluation_order

        store = open_dataset(paths[0])
        pattern = args.order if args.order in ORDER_PATTERNS else DEFAULT_ORDER
        predict = (_mean_pose(args, store, pattern) if args.predictor.strip() == "mean-pose"
                   else parse_predictor(args.predictor, store, pattern, args.seed))
        predict, order, ordered = evaluation_order(predict, args.order, args.order_file, pattern=pattern,
                                                   search=args.order_search)
        name, out = args.predictor, args.out
    else:
        from spaformer.engine.inference import checkpoint_evaluation
        from spaformer.engine.reports import default_report_dir

        ckpt = paths[0]
        setup = checkpoint_evaluation(ckpt, args.order, args.device, args.order_search, args.order_file)
        predict, order, ordered, info, inputs = setup.predict, setup.order, setup.ordered, setup.info, setup.inputs
        data = paths[1] if len(paths) == 2 else info.get("data_path")
        if not data:
            what = f"shipped weights {info['shipped']!r}" if info.get("shipped") else f"checkpoint {ckpt}"
            raise ValueError(f"{what} does not record its dataset; give DATASET (spaformer evaluate {ckpt} DATASET)")
        store = open_dataset(data)
        name, out = str(ckpt), args.out or default_report_dir(info, args.split)
        if not args.out:
            check_report_dir(Path(out), args.overwrite)
    if out:  # never into, over or inside the dataset or the checkpoint (spaformer.safety)
        from spaformer.data.store import check_output_not_over_inputs

        check_output_not_over_inputs(Path(out), [store.root, info.get("checkpoint")], "--out")
    recorder = PoseRecorder(predict) if args.save_poses else None
    num_parts = None
    if args.min_parts is not None or args.max_parts is not None:
        num_parts = (args.min_parts or 1, args.max_parts if args.max_parts is not None else 10**9)
    from spaformer.safety import check_parallelism

    check_parallelism(args.workers, "--workers")
    config = MetricConfig(match_points=args.match_points or None, match_seed=args.seed,
                          paper_compat=args.paper_compat, workers=args.workers)
    report = evaluate_dataset(recorder or predict, store, args.split, order, args.batch_size, args.paper_compat,
                              progress=not args.no_progress, config=config, seed=args.seed,
                              categories=args.categories, num_parts=num_parts, predictor_name=name,
                              jobs=args.jobs, inputs=inputs)
    if info:
        report.meta["checkpoint"] = info
    if ordered is not None:
        report.meta.update(order=ordered.label(), order_target=order, order_scores=ordered.order_summary())
    print(report.to_markdown())
    if ordered is not None and ordered.records:
        overall = ordered.order_summary()["overall"]
        tau = "–" if overall["kendall_tau"] is None else f"{overall['kendall_tau']:.3f}"
        print(f"order {ordered.label()} vs {order}: Kendall tau {tau}, exact match "
              f"{overall['exact_match']:.1f}% ({overall['shapes']} shapes)")
    if out:
        md, js = report.write(out)
        print(f"wrote {md} and {js}")
        if recorder is not None:
            print(f"wrote {recorder.write(Path(out) / POSES_NAME, report.meta)}")
        if args.render:
            from spaformer.data.inputs import InputConfig
            from spaformer.engine.renders import render_ranked

            pngs = render_ranked(predict, store, report.records, args.render, order, args.seed,
                                 Path(out) / "renders", config,
                                 inputs=inputs if inputs is not None else InputConfig())
            print(f"wrote {len(pngs)} pictures and viewer pages into {Path(out) / 'renders'}")
    return 0
