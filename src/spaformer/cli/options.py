"""Flags shared by several subcommands, and the few values the parser needs before anything heavy loads.

``spaformer --help``, ``--version`` and argument errors must not import torch, scipy or trimesh
(they take seconds to load), so the subcommand modules import their engine code inside ``run``
and build their parsers from the values below. Each value mirrors its home (named next to it);
``tests/cli/test_fast_cli.py`` checks that they agree, so the homes stay the only place to change.
"""

from __future__ import annotations

import argparse
import re

# Mirrors of values whose homes import torch (checked by tests/cli/test_fast_cli.py).
ORDER_PATTERNS = ("diagonal", "top_to_bottom", "bottom_to_top", "descending_size", "random",
                  "given")  # spaformer.data.orders.ORDER_PATTERNS
DEFAULT_ORDER = "diagonal"  # spaformer.data.orders.DEFAULT_ORDER
DEFAULT_EVAL_BATCH_SIZE = 64  # spaformer.engine.evaluator.DEFAULT_BATCH_SIZE
PREDICTOR_NAMES = ("identity", "gt", "noisy-gt:SIGMA", "mean-pose")  # spaformer.scoring.predictors
DEFAULT_MAX_PARTS = 20  # spaformer.data.record.DEFAULT_MAX_PARTS
DEFAULT_POINTS_PER_PART = 1000  # spaformer.data.record.DEFAULT_POINTS_PER_PART
SYNTH_PRESETS = ("tiny", "quickstart", "full", "flatpack")  # spaformer.data.synthetic.presets.PRESETS
SHAPEASSEMBLY_CATEGORIES = {"chair": "Chair", "table": "Table",
                            "storage": "StorageFurniture"}  # ...importers.shapeassembly.importer

DEVICE_CHOICES = ("auto", "cpu", "cuda", "cuda:N")
_DEVICE = re.compile(r"auto|cpu|cuda(:\d+)?")


def device(text: str) -> str:
    """The ``--device`` value: auto, cpu, cuda or cuda:N (an argparse error listing them otherwise)."""
    if not _DEVICE.fullmatch(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a device (choose from {', '.join(DEVICE_CHOICES)})")
    return text


def add_device(p: argparse.ArgumentParser, what: str = "the model") -> None:
    """``--device`` with the same default (auto: CUDA when available, else CPU) in every command."""
    p.add_argument("--device", type=device, default="auto", metavar="DEVICE",
                   help=f"where {what} runs: {', '.join(DEVICE_CHOICES)} (default: auto, CUDA when "
                        f"available, else CPU)")


def seed(text: str) -> int:
    """A ``--seed`` value: an integer from 0 to ``safety.MAX_SEED`` (an argparse error naming the flag)."""
    from spaformer import safety  # standard library only

    try:
        value: int | str = int(text)
    except ValueError:
        value = text
    try:
        return safety.check_seed(value, "the value")  # type: ignore[arg-type]
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("the value: ")) from None


def points_per_part(text: str) -> int:
    """A ``--points`` value of a dataset build: 1 .. ``safety.MAX_POINTS_PER_PART`` (an argparse error
    naming the flag otherwise), checked before anything is sampled."""
    from spaformer import safety  # standard library only

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of points per part, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"points per part must be >= 1, got {n}")
    try:
        return safety.check_points_per_part(n, "")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).strip()) from None


def add_no_progress(p: argparse.ArgumentParser) -> None:
    """``--no-progress``: the same flag, with the same words, in every command that shows a bar."""
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def comma_list(text: str) -> tuple[str, ...]:
    """'a,b, c' -> ('a', 'b', 'c'): every list-valued flag takes one comma-separated word."""
    items = tuple(dict.fromkeys(w.strip() for w in text.split(",") if w.strip()))
    if not items:
        raise argparse.ArgumentTypeError(f"{text!r}: no item (give a comma-separated list)")
    return items


def add_overwrite(p: argparse.ArgumentParser, what: str = "an existing --out directory") -> None:
    p.add_argument("--overwrite", action="store_true", help=f"replace {what}")
