"""A read-only view of a dataset whose test split leaves out shapes another dataset trains on.

The synthetic ``quickstart`` and ``full`` presets draw shape k of a category from the same random
stream, so 290 of the 400 quickstart test shapes are in ``full``'s training split. To compare a
model trained on ``full`` with one trained on ``quickstart`` on shapes neither has seen, this
makes ``OUT``: symbolic links to every array of ``DATASET`` (nothing is copied or changed) and a
``test`` split of ``DATASET``'s test shapes that are in no train or val split of ``OTHER``.

    python docs/results/real-furniture/clean_view.py data/synthetic-full data/synthetic-quickstart OUT
"""

from __future__ import annotations

import argparse
from pathlib import Path

from spaformer.data.store import open_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("other", type=Path)
    ap.add_argument("out", type=Path)
    args = ap.parse_args()
    data, other = open_dataset(args.dataset), open_dataset(args.other)
    seen = {other.shape_ids[i] for split in ("train", "val") for i in other.split(split)}
    clean = [data.shape_ids[i] for i in data.split("test") if data.shape_ids[i] not in seen]
    args.out.mkdir(parents=True)
    for f in args.dataset.resolve().iterdir():
        if f.is_file():
            (args.out / f.name).symlink_to(f)
    (args.out / "splits").mkdir()
    for split in ("train", "val"):
        (args.out / "splits" / f"{split}.txt").write_text("")
    (args.out / "splits" / "test.txt").write_text("".join(f"{s}\n" for s in clean))
    print(f"{args.out}: test = {len(clean)} of {len(data.split('test'))} test shapes of {args.dataset} "
          f"(left out: {len(data.split('test')) - len(clean)} in {args.other}'s train/val)")


if __name__ == "__main__":
    main()
