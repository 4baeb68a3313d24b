"""Build configurations of the synthetic benchmark (:class:`SynthConfig`) and the named presets.

- ``tiny``: for tests. All 21 categories, 3 shapes each, 64 points per part (seconds).
- ``quickstart``: the CPU demo. 2,000 shapes in the paper's category proportions with a floor of
  30 shapes per category, 256 points per part.
- ``full``: about the size of PartNet-Assembly. 23,000 shapes in the paper's proportions, 1,000
  points per part (the paper's setting).
- ``flatpack``: real flat-pack furniture's decompositions. 6,000 shapes of Chair, Table,
  StorageFurniture and Bed (weights 3 : 3 : 3 : 1), 75 % of them from the flat-pack generators and
  the rest classic, 1,000 points per part.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from spaformer.data.synthetic.categories import (
    CATEGORIES,
    FLATPACK_WEIGHTS,
    PAPER_TEST_COUNTS,
    parse_categories,
)

DATA_ENV = "SPAFORMER_DATA"
DEFAULT_QUICKSTART_DIR = Path("data") / "synthetic-quickstart"
# Category weights by name; "uniform" weighs every category 1.
WEIGHT_TABLES: dict[str, Mapping[str, int]] = {"paper": PAPER_TEST_COUNTS, "flatpack": FLATPACK_WEIGHTS}
PROPORTIONS = ("paper", "uniform", "flatpack")
MAX_STRETCH = 1.0  # factors within e^-1..e^1
# Fields added after the first release: meta.json records them only when they differ from their
# default, so that a build of an older preset writes the same bytes as before they existed.
LATER_FIELDS = {"flatpack_share": 0.0, "stretch": 0.0}


@dataclass(frozen=True)
class SynthConfig:
    """What to build.

    num_shapes: total over ``categories``, allocated by ``proportions`` ("paper": the paper's
    test-split counts; "uniform": equal; "flatpack": :data:`FLATPACK_WEIGHTS`, furniture only) with
    at least ``min_per_category`` shapes each.
    points_per_part: N of every part. seed: the dataset's seed (shape k of category c always gets
    the random streams of (seed, c, k), whatever the other settings). split_fractions: train,
    val, test shares, applied per category. flatpack_share: the probability that a shape of
    Chair, Table, StorageFurniture or Bed comes from the flat-pack generators (0: the classic
    benchmark; any share > 0 also moves every shape to other random streams, see
    :mod:`spaformer.data.synthetic.builder`). stretch: 0 (none) or the largest |log| of the
    random per-axis factors every shape is scaled by (:mod:`spaformer.data.synthetic.stretch`).
    """

    name: str
    num_shapes: int
    points_per_part: int
    proportions: str = "paper"
    min_per_category: int = 1
    categories: tuple[str, ...] = CATEGORIES
    seed: int = 0
    split_fractions: tuple[float, float, float] = (0.7, 0.1, 0.2)
    flatpack_share: float = 0.0
    stretch: float = 0.0

    def __post_init__(self) -> None:
        if self.proportions not in PROPORTIONS:
            raise ValueError(f"proportions must be one of {', '.join(PROPORTIONS)}, got {self.proportions!r}")
        if not self.categories:
            raise ValueError("no categories to build")
        unknown = [c for c in self.categories if c not in CATEGORIES]
        if unknown:
            raise ValueError(f"unknown category {unknown[0]!r} (choose from {', '.join(CATEGORIES)})")
        if len(set(self.categories)) != len(self.categories):
            raise ValueError(f"categories listed twice in {self.categories}")
        table = WEIGHT_TABLES.get(self.proportions)
        if table is not None:
            unweighted = [c for c in self.categories if table.get(c, 0) <= 0]
            if unweighted:
                raise ValueError(
                    f"category {unweighted[0]!r} has no weight in the {self.proportions!r} proportions "
                    f"(weighted: {', '.join(table)})"
                )
        if not 0.0 <= self.flatpack_share <= 1.0:
            raise ValueError(f"flatpack share must be in [0, 1], got {self.flatpack_share}")
        if not 0.0 <= self.stretch <= MAX_STRETCH:
            raise ValueError(f"stretch must be in [0, {MAX_STRETCH}] (largest |log| of a factor), got {self.stretch}")
        if self.num_shapes < len(self.categories):
            raise ValueError(
                f"number of shapes ({self.num_shapes}) must be at least the number of categories "
                f"({len(self.categories)})"
            )
        if self.points_per_part < 1:
            raise ValueError(f"points per part must be >= 1, got {self.points_per_part}")
        if self.min_per_category < 1:
            raise ValueError(f"min_per_category must be >= 1, got {self.min_per_category}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        fr = self.split_fractions
        if len(fr) != 3 or min(fr) < 0 or not math.isclose(sum(fr), 1.0, abs_tol=1e-9):
            raise ValueError(
                f"split fractions (train, val, test) must be 3 non-negative numbers summing to 1, got {fr}"
            )

    def category_counts(self) -> dict[str, int]:
        """Shapes per category (in canonical category order), summing to ``num_shapes``."""
        table = WEIGHT_TABLES.get(self.proportions)
        weights = {c: (table[c] if table is not None else 1) for c in self.categories}
        floor = min(self.min_per_category, self.num_shapes // len(self.categories))
        return allocate(self.num_shapes, weights, floor)

    def to_json(self) -> dict:
        """The config as plain JSON values (recorded in the dataset's meta.json; the fields of
        :data:`LATER_FIELDS` only when they differ from their default)."""
        d = dataclasses.asdict(self)
        for name, default in LATER_FIELDS.items():
            if d[name] == default:
                del d[name]
        d["categories"] = list(self.categories)
        d["split_fractions"] = list(self.split_fractions)
        return d


def allocate(total: int, weights: Mapping[str, float], floor: int) -> dict[str, int]:
    """Split ``total`` into integer counts proportional to ``weights``, each at least ``floor``.

    Categories whose proportional share falls below the floor get exactly the floor; the rest is
    shared proportionally by largest remainder (ties by order). Deterministic.
    """
    names = list(weights)
    if floor * len(names) > total:
        raise ValueError(f"cannot give {len(names)} categories at least {floor} shapes each out of {total}")
    fixed: dict[str, int] = {}
    while True:
        free = [c for c in names if c not in fixed]
        remaining = total - sum(fixed.values())
        wsum = sum(weights[c] for c in free)
        low = [c for c in free if remaining * weights[c] / wsum < floor]
        if not low:
            break
        for c in low:
            fixed[c] = floor
    shares = {c: remaining * weights[c] / wsum for c in free}
    counts = {c: int(math.floor(s)) for c, s in shares.items()}
    left = remaining - sum(counts.values())
    for c in sorted(free, key=lambda c: (-(shares[c] - counts[c]), names.index(c)))[:left]:
        counts[c] += 1
    counts.update(fixed)
    return {c: counts[c] for c in names}


PRESETS: dict[str, SynthConfig] = {
    "tiny": SynthConfig("tiny", num_shapes=63, points_per_part=64, proportions="uniform"),
    "quickstart": SynthConfig("quickstart", num_shapes=2000, points_per_part=256, min_per_category=30),
    "full": SynthConfig("full", num_shapes=23000, points_per_part=1000, min_per_category=30),
    "flatpack": SynthConfig(
        "flatpack",
        num_shapes=6000,
        points_per_part=1000,
        proportions="flatpack",
        min_per_category=30,
        categories=tuple(FLATPACK_WEIGHTS),
        flatpack_share=0.75,
    ),
}


def get_preset(name: str) -> SynthConfig:
    """The named preset; ValueError naming the unknown preset otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})") from None


def configure(
    preset: str,
    *,
    shapes: int | None = None,
    categories: str | None = None,
    points: int | None = None,
    seed: int | None = None,
    flatpack_share: float | None = None,
    stretch: float | None = None,
) -> SynthConfig:
    """A preset with overrides (the ``spaformer data synth`` options).

    categories: comma-separated names; without ``shapes`` the chosen categories keep the counts
    they have in the preset; with ``shapes`` that total is shared among them by the preset's
    proportions.
    """
    cfg = get_preset(preset)
    changes: dict = {}
    if categories:
        cats = parse_categories(categories)
        outside = [c for c in cats if c not in cfg.categories]
        if outside:
            raise ValueError(
                f"category {outside[0]!r} is not in the {preset} preset (it builds {', '.join(cfg.categories)})"
            )
        if shapes is None:
            counts = cfg.category_counts()
            shapes = sum(counts[c] for c in cats)
        changes["categories"] = cats
    if shapes is not None:
        changes["num_shapes"] = shapes
    if points is not None:
        changes["points_per_part"] = points
    if seed is not None:
        changes["seed"] = seed
    if flatpack_share is not None:
        changes["flatpack_share"] = flatpack_share
    if stretch is not None:
        changes["stretch"] = stretch
    return dataclasses.replace(cfg, **changes) if changes else cfg


def default_dataset_dir() -> Path:
    """Where the quickstart data lives: ``$SPAFORMER_DATA`` if set, else ``./data/synthetic-quickstart``
    (relative to the working directory, returned absolute)."""
    env = os.environ.get(DATA_ENV)
    path = Path(env).expanduser() if env else DEFAULT_QUICKSTART_DIR
    return path if path.is_absolute() else Path.cwd() / path


def ensure_quickstart_dataset(
    path: str | os.PathLike | None = None, *, workers: int | None = None, progress: bool = True
) -> Path:
    """The quickstart dataset at ``path`` (default :func:`default_dataset_dir`), built if missing.

    An existing directory is opened and validated (any valid dataset is accepted, so a user may
    point ``SPAFORMER_DATA`` at their own); an invalid one raises DatasetFormatError rather than
    being replaced. workers: build processes (default: all cores).
    """
    from spaformer.data.store import open_dataset
    from spaformer.data.synthetic.builder import build_synthetic_dataset

    target = Path(path) if path is not None else default_dataset_dir()
    if target.exists():
        open_dataset(target)
        return target
    return build_synthetic_dataset(get_preset("quickstart"), target, workers=workers, progress=progress)
