"""``spaformer weights [NAME ...]``: the shipped checkpoints and their model cards.

Lists every folder of ``spaformer/assets/weights/`` (see :mod:`spaformer.engine.weights`) with what
its ``checkpoint.json`` records: the model, the training data, the number of updates and the
metrics. Any listed name works wherever a checkpoint is taken (``assemble``, ``evaluate``, ``demo
--weights``, ``spaformer.load``). Reads no weights and imports no torch.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "weights", help="list the shipped weights with their model cards (data, updates, metrics)",
        description="List the checkpoints shipped inside the package with their model cards: the model, "
                    "the data it was trained on, the number of updates and the recorded metrics. Each name "
                    "works wherever a checkpoint is taken (assemble, evaluate, demo --weights).",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="shipped weights to show (default: all)")
    p.add_argument("--json", action="store_true", help="print the model cards as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spaformer.engine.weights import list_pretrained, model_card

    cards = [model_card(n) for n in args.names] if args.names else list_pretrained()
    if args.json:
        print(json.dumps([asdict(c) | {"path": str(c.path)} for c in cards], indent=1))
        return 0
    if not cards:
        print("no shipped weights in this install (spaformer/assets/weights is empty)")
        return 0
    print("\n\n".join(c.summary() for c in cards))
    return 0
