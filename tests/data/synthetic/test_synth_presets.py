"""Presets, category allocation and their validation errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from spaformer.data.synthetic.categories import CATEGORIES, PAPER_TEST_COUNTS, parse_categories, shape_id
from spaformer.data.synthetic.presets import (
    PRESETS,
    SynthConfig,
    allocate,
    configure,
    default_dataset_dir,
    get_preset,
)


def test_allocate_exact_proportions():
    assert allocate(8, {"a": 1, "b": 1, "c": 2}, 1) == {"a": 2, "b": 2, "c": 4}


def test_allocate_floor_then_proportional_rest():
    # shares 1, 1, 8 -> a and b are raised to the floor 2, c gets the other 6.
    assert allocate(10, {"a": 1, "b": 1, "c": 8}, 2) == {"a": 2, "b": 2, "c": 6}


def test_allocate_largest_remainder_ties_by_order():
    assert allocate(10, {"a": 1, "b": 1, "c": 1}, 1) == {"a": 4, "b": 3, "c": 3}


def test_allocate_rejects_impossible_floor():
    with pytest.raises(ValueError, match="at least 5"):
        allocate(9, {"a": 1, "b": 1}, 5)


def test_tiny_has_three_shapes_of_every_category():
    counts = get_preset("tiny").category_counts()
    assert counts == {c: 3 for c in CATEGORIES}
    assert get_preset("tiny").points_per_part == 64


def test_quickstart_follows_paper_proportions_with_floor():
    cfg = get_preset("quickstart")
    counts = cfg.category_counts()
    assert sum(counts.values()) == 2000 and cfg.points_per_part == 256
    assert min(counts.values()) == 30
    assert counts["Bed"] == 30 and counts["Bag"] == 30  # raised to the floor
    # Above the floor, counts keep the paper's ratios (to rounding): Table/Chair = 1513/1067.
    assert counts["Table"] / counts["Chair"] == pytest.approx(1513 / 1067, rel=0.01)
    assert counts["Table"] > counts["Chair"] > counts["Lamp"] > counts["StorageFurniture"]


def test_full_is_partnet_assembly_sized():
    cfg = get_preset("full")
    counts = cfg.category_counts()
    assert sum(counts.values()) == 23000 and cfg.points_per_part == 1000
    total = sum(PAPER_TEST_COUNTS.values())
    for c in CATEGORIES:
        assert counts[c] == pytest.approx(23000 * PAPER_TEST_COUNTS[c] / total, abs=1)


def test_configure_overrides():
    cfg = configure("quickstart", shapes=100, points=32, seed=7)
    assert (cfg.num_shapes, cfg.points_per_part, cfg.seed, cfg.name) == (100, 32, 7, "quickstart")
    sub = configure("quickstart", categories="chair, TABLE")
    full = get_preset("quickstart").category_counts()
    assert sub.categories == ("Chair", "Table")
    assert sum(sub.category_counts().values()) == full["Chair"] + full["Table"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"preset": "huge"}, "unknown preset 'huge'"),
        ({"preset": "tiny", "categories": "Chair,Sofa"}, "unknown category 'Sofa'"),
        ({"preset": "tiny", "shapes": 5}, "at least the number of categories"),
        ({"preset": "tiny", "points": 0}, "points per part"),
        ({"preset": "tiny", "seed": -1}, "seed"),
    ],
)
def test_configure_errors_name_the_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        configure(**kwargs)


def test_config_validation():
    base = PRESETS["tiny"]
    with pytest.raises(ValueError, match="proportions"):
        dataclasses.replace(base, proportions="zipf")
    with pytest.raises(ValueError, match="split fractions"):
        dataclasses.replace(base, split_fractions=(0.5, 0.1, 0.1))
    with pytest.raises(ValueError, match="twice"):
        SynthConfig("x", 10, 8, categories=("Chair", "Chair"))


def test_parse_categories_and_ids():
    assert parse_categories(None) == CATEGORIES
    assert parse_categories("mug,Chair") == ("Chair", "Mug")  # canonical order
    assert shape_id("TrashCan", 123) == "trashcan_000123"


def test_default_dataset_dir(monkeypatch, tmp_path):
    monkeypatch.delenv("SPAFORMER_DATA", raising=False)
    monkeypatch.chdir(tmp_path)
    assert default_dataset_dir() == tmp_path / "data" / "synthetic-quickstart"
    monkeypatch.setenv("SPAFORMER_DATA", str(tmp_path / "elsewhere"))
    assert default_dataset_dir() == tmp_path / "elsewhere"
    monkeypatch.setenv("SPAFORMER_DATA", "rel/dir")
    assert default_dataset_dir() == Path.cwd() / "rel" / "dir"


def test_flatpack_preset_is_furniture_heavy():
    cfg = get_preset("flatpack")
    assert cfg.category_counts() == {"Chair": 1800, "Table": 1800, "StorageFurniture": 1800, "Bed": 600}
    assert (cfg.num_shapes, cfg.points_per_part, cfg.flatpack_share) == (6000, 1000, 0.75)
    assert cfg.to_json()["flatpack_share"] == 0.75
    assert configure("quickstart", flatpack_share=0.5).flatpack_share == 0.5
    assert configure("flatpack", categories="bed").category_counts() == {"Bed": 600}


def test_older_presets_record_the_same_config():
    """meta.json of the presets that existed before the flat-pack share records the same fields as
    then (the share at its default 0 is left out), so their builds keep their bytes."""
    old = ["name", "num_shapes", "points_per_part", "proportions", "min_per_category", "categories", "seed",
           "split_fractions"]
    for name in ("tiny", "quickstart", "full"):
        assert list(get_preset(name).to_json()) == old, name
        assert get_preset(name).flatpack_share == 0.0
    assert get_preset("quickstart").to_json() == {
        "name": "quickstart", "num_shapes": 2000, "points_per_part": 256, "proportions": "paper",
        "min_per_category": 30, "categories": list(CATEGORIES), "seed": 0, "split_fractions": [0.7, 0.1, 0.2],
    }


def test_flatpack_options_are_checked():
    with pytest.raises(ValueError, match="flatpack share must be in"):
        configure("quickstart", flatpack_share=1.5)
    with pytest.raises(ValueError, match="'Mug' is not in the flatpack preset"):
        configure("flatpack", categories="Mug")
    with pytest.raises(ValueError, match="'Mug' has no weight in the 'flatpack' proportions"):
        SynthConfig("x", 10, 8, proportions="flatpack", categories=("Chair", "Mug"))
