"""``spaformer quickstart``: the main job on the built-in data, from nothing to a metric table.

Builds the synthetic quickstart set if it is missing, trains ``configs/quickstart.yaml``, evaluates
the best checkpoint on the test split and prints the table and where the report and pictures are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from spaformer.cli.options import add_device, add_no_progress


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "quickstart",
        help="build the synthetic quickstart data, train the quickstart model, evaluate it",
        description="The main job on the built-in data: builds the synthetic quickstart set if missing "
        "(default ./data/synthetic-quickstart, or $SPAFORMER_DATA), trains the quickstart config into "
        "runs/quickstart (replacing an earlier quickstart run unless --resume), evaluates the best "
        "checkpoint on the test split and prints the metric table.",
    )
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                   help="dotted overrides of configs/quickstart.yaml, e.g. train.epochs=5")
    p.add_argument("--data", help="dataset directory (default: the synthetic quickstart set)")
    p.add_argument("--run-dir", default="runs/quickstart", help="run directory (default: runs/quickstart)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted quickstart run")
    p.add_argument("--render", type=int, default=3, metavar="N",
                   help="render the N best and N worst test shapes (default 3; 0: none)")
    add_device(p, "training and evaluation")
    add_no_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spaformer.data.synthetic.presets import default_dataset_dir, ensure_quickstart_dataset
    from spaformer.engine.config import load_config
    from spaformer.engine.reports import evaluate_run
    from spaformer.engine.trainer import Trainer

    data_dir = Path(args.data) if args.data else default_dataset_dir()
    if not args.data:
        ensure_quickstart_dataset(data_dir)
    from spaformer.cli.train import cli_overrides

    cfg = load_config("quickstart", [*cli_overrides(args), *args.overrides, f"data.path={data_dir}",
                                     f"train.out_dir={args.run_dir}"])
    if Path(args.run_dir).exists() and not args.resume:
        print(f"replacing the earlier quickstart run in {args.run_dir} (pass --resume to continue it instead)")
    result = Trainer(cfg, resume=args.resume, overwrite=not args.resume).fit()
    checkpoint = result.best_checkpoint or result.last_checkpoint
    report_dir = evaluate_run(checkpoint, data_dir, split=cfg.data.test_split, render=args.render,
                              device=cfg.train.device, progress=cfg.train.progress)
    print(f"\nrun directory:   {result.run_dir}")
    print(f"checkpoint:      {checkpoint}")
    print(f"training curves: {result.run_dir / 'curves.png'}")
    print(f"test report:     {report_dir / 'metrics.md'} (and metrics.json)")
    pictures = sorted((report_dir / "renders").glob("*.png"))
    if pictures:
        print(f"pictures:        {report_dir / 'renders'} ({len(pictures)} PNGs of the best and worst test "
              f"shapes, with viewer pages)")
    return 0
