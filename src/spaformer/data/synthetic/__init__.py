"""The built-in synthetic benchmark: procedural part-decomposed objects of the paper's 21 categories.

Each category has a generator (``rng -> list[Part]``) that builds labelled part meshes from
parametric primitives (:mod:`.primitives`), one module per family: :mod:`.seating` (Chair),
:mod:`.tables` (Table), :mod:`.storage` (StorageFurniture), :mod:`.furnishings` (Bed, Door, Lamp,
Clock), :mod:`.appliances` (Dishwasher, Refrigerator, Display, Laptop, Earphone), :mod:`.vessels`
(Bottle, Bowl, Mug, Vase, TrashCan) and :mod:`.daily` (Bag, Hat, Knife, Faucet). Flat-pack
decompositions of Chair, Table, StorageFurniture and Bed (frames that include their legs, panels
with cut-outs, L and U profiles, five-board drawers, plinths) come from :mod:`.flatpack_seating`,
:mod:`.flatpack_tables`, :mod:`.flatpack_storage` and :mod:`.flatpack_furnishings`, built of the
board shapes of :mod:`.panels`, for a share of the shapes of a build. :mod:`.builder` samples the
meshes, turns them into records with :func:`spaformer.data.record.build_assembly` and writes the
dataset; :mod:`.presets` holds the build configurations (``tiny``, ``quickstart``, ``full``,
``flatpack``). See docs/synthetic.md.
"""

from spaformer.data.synthetic.builder import build_shape, build_synthetic_dataset, generate_parts
from spaformer.data.synthetic.categories import CATEGORIES, FURNITURE, PAPER_TEST_COUNTS, shape_id
from spaformer.data.synthetic.presets import (
    PRESETS,
    SynthConfig,
    configure,
    default_dataset_dir,
    ensure_quickstart_dataset,
    get_preset,
)

__all__ = [
    "CATEGORIES",
    "FURNITURE",
    "PAPER_TEST_COUNTS",
    "PRESETS",
    "SynthConfig",
    "build_shape",
    "build_synthetic_dataset",
    "configure",
    "default_dataset_dir",
    "ensure_quickstart_dataset",
    "generate_parts",
    "get_preset",
    "shape_id",
]
