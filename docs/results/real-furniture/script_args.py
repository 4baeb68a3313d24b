"""The command line every report script of this folder shares: ``CHECKPOINT DATASET [--split S]
[--order MODE]``, read as ``spaformer evaluate`` reads them (the scripts put this folder first on
``sys.path`` by being run as ``python docs/results/real-furniture/NAME.py``)."""

from __future__ import annotations

import argparse


def checkpoint_parser(doc: str, split: str = "test") -> argparse.ArgumentParser:
    """A parser described by ``doc``'s first line with the shared arguments; add a script's own."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("checkpoint", help="a checkpoint or run directory, or a shipped name such as general")
    parser.add_argument("dataset", help="a packed dataset directory")
    parser.add_argument("--split", default=split, help=f"the split to score (default: {split})")
    parser.add_argument("--order", default="diagonal", help="an evaluate --order mode (default: diagonal)")
    return parser
