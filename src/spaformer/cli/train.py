"""``spaformer train CONFIG [key=value ...] [--resume] [--overwrite] [--device D] [--no-progress]``."""

from __future__ import annotations

import argparse

from spaformer.cli.options import add_device, add_no_progress


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a model from a YAML config",
        description="Train a model from a YAML experiment config (see configs/). Overrides are dotted "
        "keys, e.g. train.epochs=5 model.d_model=128 data.path=DIR; lists in brackets, e.g. "
        "model.pointnet_widths=[16,32]. Under torchrun the same command trains with "
        "DistributedDataParallel (gloo on CPU, NCCL on GPUs).",
    )
    p.add_argument("config", help="YAML experiment config, e.g. configs/quickstart.yaml, or a built-in "
                                  "config name (quickstart, paper/chair, ...)")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="dotted config overrides")
    p.add_argument("--run-dir", help="run directory (default: train.out_dir of the config)")
    p.add_argument("--resume", action="store_true", help="continue the run in the run directory")
    p.add_argument("--overwrite", action="store_true", help="delete an existing run directory first")
    add_device(p, "training")
    add_no_progress(p)
    p.set_defaults(func=run)


def cli_overrides(args: argparse.Namespace) -> list[str]:
    """The config overrides of the flags (``--device`` -> ``train.device``, ``--no-progress`` ->
    ``train.progress=false``), placed before the KEY=VALUE overrides: an explicit ``train.device=``
    given after them wins. ``--device auto`` (the default) leaves the config's value alone."""
    out = [f"train.device={args.device}"] if args.device != "auto" else []
    return out + (["train.progress=false"] if args.no_progress else [])


def run(args: argparse.Namespace) -> int:
    from spaformer.engine.config import load_config
    from spaformer.engine.trainer import Trainer

    cfg = load_config(args.config, [*cli_overrides(args), *args.overrides])
    result = Trainer(cfg, run_dir=args.run_dir, resume=args.resume, overwrite=args.overwrite).fit()
    if result.best_metrics:
        m = result.best_metrics
        if any(k in m for k in ("PA", "CA", "SR")):
            shown = "  ".join(f"{k} {m.get(k, float('nan')):.2f}" for k in ("PA", "CA", "SR"))
        else:  # a model with its own validation metrics (e.g. the order predictor's kendall_tau)
            shown = "  ".join(f"{k} {v:.3f}" for k, v in m.items() if k != "epoch")
        print(f"best validation epoch {result.best_epoch}: {shown}")
    print(f"run directory: {result.run_dir}")
    print(f"best checkpoint: {result.best_checkpoint}")
    return 0
