"""The uniform average of the weights of several checkpoints of one model (a "model soup").

    python docs/results/real-furniture/soup.py OUT CHECKPOINT CHECKPOINT...

Every floating-point tensor is the mean of the checkpoints' (computed in float64), the others
(BatchNorm's update counts) are the first checkpoint's; the checkpoints must have one model
config and the same tensors. OUT is an ordinary checkpoint directory (``spaformer evaluate OUT
...``) whose checkpoint.json is the first checkpoint's metadata with a ``soup`` list of the
checkpoints averaged. OUT must not exist.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from spaformer.engine.checkpoint import load_checkpoint, save_checkpoint


def average_weights(states: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The mean of equal-keyed state dicts: floating tensors averaged, the others the first's."""
    keys = states[0].keys()
    for s in states[1:]:
        if s.keys() != keys or any(s[k].shape != states[0][k].shape for k in keys):
            raise SystemExit("the checkpoints do not have the same tensors (another model config?)")
    return {k: (torch.stack([s[k].double() for s in states]).mean(0).to(states[0][k].dtype)
                if states[0][k].is_floating_point() else states[0][k]) for k in keys}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the checkpoint directory to write (must not exist)")
    parser.add_argument("checkpoints", nargs="+", help="checkpoint directories of one model config")
    args = parser.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; give a new directory")
    loaded = [load_checkpoint(c) for c in args.checkpoints]
    if any(c.meta["model"] != loaded[0].meta["model"] for c in loaded[1:]):
        raise SystemExit("the checkpoints have different model configs")
    model = loaded[0].build_model()
    model.load_state_dict(average_weights([c.state_dict for c in loaded]), strict=True)
    meta = {k: v for k, v in loaded[0].meta.items() if k not in ("format", "version", "versions", "files")}
    meta["soup"] = [str(c) for c in args.checkpoints]
    save_checkpoint(args.out, model, meta)
    print(f"wrote {args.out}: the mean of {len(loaded)} checkpoints")


if __name__ == "__main__":
    main()
