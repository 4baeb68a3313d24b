"""The 21 categories of the synthetic benchmark: names, generators, paper proportions, id prefixes,
and the flat-pack generators of the furniture categories (:data:`FLATPACK_GENERATORS`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from spaformer.data.synthetic import (
    appliances,
    daily,
    flatpack_furnishings,
    flatpack_seating,
    flatpack_storage,
    flatpack_tables,
    furnishings,
    seating,
    storage,
    tables,
    vessels,
)
from spaformer.data.synthetic.parts import Part

Generator = Callable[[np.random.Generator], list[Part]]

# The order is part of the data: a category's index seeds its shapes' random streams.
GENERATORS: dict[str, Generator] = {
    "Chair": seating.chair,
    "Table": tables.table,
    "StorageFurniture": storage.storage_furniture,
    "Bag": daily.bag,
    "Bed": furnishings.bed,
    "Bottle": vessels.bottle,
    "Bowl": vessels.bowl,
    "Clock": furnishings.clock,
    "Dishwasher": appliances.dishwasher,
    "Display": appliances.display,
    "Door": furnishings.door,
    "Earphone": appliances.earphone,
    "Faucet": daily.faucet,
    "Hat": daily.hat,
    "Knife": daily.knife,
    "Lamp": furnishings.lamp,
    "Laptop": appliances.laptop,
    "Mug": vessels.mug,
    "Refrigerator": appliances.refrigerator,
    "TrashCan": vessels.trash_can,
    "Vase": vessels.vase,
}
CATEGORIES: tuple[str, ...] = tuple(GENERATORS)
FURNITURE: tuple[str, ...] = ("Chair", "Table", "StorageFurniture")

# The decompositions of real flat-pack furniture (frames that include their legs, panels with
# cut-outs, L and U profiles, five-board drawers, plinths): used for a share of the shapes of these
# categories when a build asks for it (``SynthConfig.flatpack_share``).
FLATPACK_GENERATORS: dict[str, Generator] = {
    "Chair": flatpack_seating.chair,
    "Table": flatpack_tables.table,
    "StorageFurniture": flatpack_storage.storage_furniture,
    "Bed": flatpack_furnishings.bed,
}
# Category weights of the `flatpack` preset: furniture only, storage as common as chairs and tables
# (bookcases, cabinets, shelves and TV units are most of what is sold flat-packed), beds rarer.
FLATPACK_WEIGHTS: dict[str, int] = {"Chair": 3, "Table": 3, "StorageFurniture": 3, "Bed": 1}

# Test-split shape counts per category of PartNet-Assembly (the SPAFormer paper, table 1): used
# as the category proportions of the `quickstart` and `full` presets.
PAPER_TEST_COUNTS: dict[str, int] = {
    "Chair": 1067,
    "Table": 1513,
    "StorageFurniture": 280,
    "Lamp": 407,
    "Vase": 232,
    "Display": 191,
    "Faucet": 132,
    "Clock": 88,
    "Bottle": 84,
    "Laptop": 82,
    "Knife": 77,
    "Earphone": 53,
    "Dishwasher": 51,
    "Door": 51,
    "Hat": 45,
    "Bowl": 39,
    "TrashCan": 38,
    "Mug": 35,
    "Refrigerator": 31,
    "Bag": 29,
    "Bed": 16,
}


def category_index(name: str) -> int:
    """Position of a category in :data:`CATEGORIES` (seeds its random streams)."""
    try:
        return CATEGORIES.index(name)
    except ValueError:
        raise ValueError(f"unknown category {name!r} (choose from {', '.join(CATEGORIES)})") from None


def shape_id(category: str, index: int) -> str:
    """Shape id of the ``index``-th shape of a category, e.g. ``chair_000123``."""
    return f"{category.lower()}_{index:06d}"


def parse_categories(text: str | None) -> tuple[str, ...]:
    """Categories named in a comma-separated list (case-insensitive), in canonical order; all when
    ``text`` is None or empty. Raises ValueError naming an unknown category."""
    if not text:
        return CATEGORIES
    lookup = {c.lower(): c for c in CATEGORIES}
    chosen = set()
    for raw in text.split(","):
        name = raw.strip()
        if not name:
            continue
        if name.lower() not in lookup:
            raise ValueError(f"unknown category {name!r} (choose from {', '.join(CATEGORIES)})")
        chosen.add(lookup[name.lower()])
    if not chosen:
        raise ValueError(f"no category named in {text!r}")
    return tuple(c for c in CATEGORIES if c in chosen)
