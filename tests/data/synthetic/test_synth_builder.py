"""Building and writing the synthetic dataset: determinism, splits, the quickstart helper, and the
classic shapes unchanged by the flat-pack generators."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from spaformer.data.store import DatasetExistsError, DatasetFormatError, open_dataset
from spaformer.data.synthetic import CATEGORIES, builder, generate_parts, presets
from spaformer.data.synthetic.builder import (
    ShapeTask,
    assign_splits,
    build_synthetic_dataset,
    isolated_parts,
    shape_tasks,
)
from spaformer.data.synthetic.presets import SynthConfig, ensure_quickstart_dataset

SMALL = SynthConfig(
    "small", num_shapes=6, points_per_part=32, proportions="uniform", categories=("Chair", "Lamp", "Mug")
)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_whatever_the_workers(tmp_path):
    a = build_synthetic_dataset(SMALL, tmp_path / "a", workers=1, progress=False)
    b = build_synthetic_dataset(SMALL, tmp_path / "b", workers=2, progress=False)
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys() and "points.npy" in fa
    assert all(fa[k] == fb[k] for k in fa)


def test_other_seed_other_shapes(tmp_path):
    a = build_synthetic_dataset(SMALL, tmp_path / "a", workers=1, progress=False)
    c = build_synthetic_dataset(dataclasses.replace(SMALL, seed=1), tmp_path / "c", workers=1, progress=False)
    assert _files(a)["points.npy"] != _files(c)["points.npy"]


def test_a_shape_does_not_depend_on_the_rest_of_the_build(tmp_path):
    """Shape k of a category is the same object in every build with that seed (and N)."""
    small = build_synthetic_dataset(SMALL, tmp_path / "s", workers=1, progress=False)
    more = dataclasses.replace(SMALL, num_shapes=9)
    big = build_synthetic_dataset(more, tmp_path / "b", workers=1, progress=False)
    s, b = open_dataset(small), open_dataset(big)
    for sid in s.shape_ids:
        np.testing.assert_array_equal(s[s.index_of(sid)].points, b[b.index_of(sid)].points)


def test_written_dataset_contents(tmp_path):
    root = build_synthetic_dataset(SMALL, tmp_path / "d", workers=1, progress=False)
    store = open_dataset(root)
    assert store.shape_ids == [
        "chair_000000",
        "chair_000001",
        "lamp_000000",
        "lamp_000001",
        "mug_000000",
        "mug_000001",
    ]
    assert store.points_per_part == 32
    meta = json.loads((root / "meta.json").read_text())
    assert meta["source"]["config"]["seed"] == 0
    assert meta["source"]["shapes_per_category"] == {"Chair": 2, "Lamp": 2, "Mug": 2}
    a = store[0]
    assert a.category == "Chair" and set(a.sem_labels) >= {"seat"}
    assert all(len(store.split(n)) >= 0 for n in ("train", "val", "test"))
    assert sorted(np.concatenate([store.split(n) for n in ("train", "val", "test")]).tolist()) == list(
        range(6)
    )


def test_existing_output_is_refused_before_building(tmp_path, monkeypatch):
    out = tmp_path / "d"
    out.mkdir()
    monkeypatch.setattr(builder, "build_shape", lambda t: pytest.fail("built a shape"))
    with pytest.raises(DatasetExistsError, match="already exists"):
        build_synthetic_dataset(SMALL, out, workers=1, progress=False)


def test_splits_are_stratified_70_10_20():
    tasks = [ShapeTask("Chair", k, 0, 8) for k in range(10)] + [ShapeTask("Mug", k, 0, 8) for k in range(20)]
    splits = assign_splits(tasks, 0, (0.7, 0.1, 0.2))
    chair = {n: sum(s.startswith("chair") for s in ids) for n, ids in splits.items()}
    mug = {n: sum(s.startswith("mug") for s in ids) for n, ids in splits.items()}
    assert chair == {"train": 7, "val": 1, "test": 2}
    assert mug == {"train": 14, "val": 2, "test": 4}
    every = sum(splits.values(), [])
    assert len(every) == len(set(every)) == 30
    assert assign_splits(tasks, 0, (0.7, 0.1, 0.2)) == splits
    assert assign_splits(tasks, 1, (0.7, 0.1, 0.2)) != splits


def test_tiny_sized_categories_still_fill_every_split():
    tasks = shape_tasks(SynthConfig("t", 63, 8, proportions="uniform"))
    splits = assign_splits(tasks, 0, (0.7, 0.1, 0.2))
    assert {n: len(v) for n, v in splits.items()} == {"train": 44, "val": 6, "test": 13}


def test_isolated_parts_counts_parts_without_contacts():
    asm = builder.build_shape(ShapeTask("Mug", 0, 0, 64))
    assert isolated_parts(asm) == 0
    lonely = dataclasses.replace(asm, contacts=np.zeros((0, 5), np.float32))
    assert isolated_parts(lonely) == asm.num_parts


def test_ensure_quickstart_dataset(tmp_path, monkeypatch):
    monkeypatch.setitem(presets.PRESETS, "quickstart", SMALL)
    out = tmp_path / "qs"
    assert ensure_quickstart_dataset(out, workers=1, progress=False) == out
    assert len(open_dataset(out)) == 6
    monkeypatch.setattr(builder, "build_synthetic_dataset", lambda *a, **k: pytest.fail("rebuilt"))
    assert ensure_quickstart_dataset(out) == out  # present: opened, not rebuilt
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(DatasetFormatError, match="meta.json"):
        ensure_quickstart_dataset(bad)


def test_ensure_quickstart_dataset_uses_the_default_dir(tmp_path, monkeypatch):
    monkeypatch.setitem(presets.PRESETS, "quickstart", SMALL)
    monkeypatch.setenv("SPAFORMER_DATA", str(tmp_path / "env"))
    assert ensure_quickstart_dataset(workers=1, progress=False) == tmp_path / "env"


def test_bad_worker_count():
    with pytest.raises(ValueError, match="workers"):
        list(builder.iter_shapes([ShapeTask("Mug", 0, 0, 8)] * 2, workers=0))


# sha256 of the part meshes (labels, keys, vertices rounded to 1e-6, faces) of the first 10 shapes
# of every category, seed 0, measured at commit 17f709f, before the flat-pack generators existed:
# the `tiny`, `quickstart` and `full` sets (their shipped weights and README numbers) are made of
# exactly these shapes.
CLASSIC_DIGEST = "44f5562478e9f567c0762b976539e9164a76c3888e359c15121cb527156f3d5a"


def _digest(flatpack_share: float) -> str:
    h = hashlib.sha256()
    for c in CATEGORIES:
        for k in range(10):
            for p in generate_parts(c, k, seed=0, flatpack_share=flatpack_share):
                h.update(f"{p.label}|{p.key}|".encode())
                h.update((np.round(p.mesh.vertices, 6) + 0.0).astype("<f8").tobytes())  # + 0.0: no -0.0
                h.update(p.mesh.faces.astype("<i8").tobytes())
    return h.hexdigest()


def test_classic_shapes_are_unchanged():
    assert _digest(0.0) == CLASSIC_DIGEST
    assert _digest(0.5) != CLASSIC_DIGEST


FLAT = SynthConfig(
    "flat", num_shapes=4, points_per_part=32, proportions="uniform", categories=("Chair", "StorageFurniture"),
    flatpack_share=1.0,
)


def test_flatpack_build_same_bytes_whatever_the_workers(tmp_path):
    a = build_synthetic_dataset(FLAT, tmp_path / "a", workers=1, progress=False)
    b = build_synthetic_dataset(FLAT, tmp_path / "b", workers=2, progress=False)
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys() and all(fa[k] == fb[k] for k in fa)
    source = json.loads((a / "meta.json").read_text())["source"]
    assert source["flatpack_version"] == builder.FLATPACK_VERSION and source["config"]["flatpack_share"] == 1.0
    classic = build_synthetic_dataset(
        dataclasses.replace(FLAT, flatpack_share=0.0), tmp_path / "c", workers=1, progress=False
    )
    source = json.loads((classic / "meta.json").read_text())["source"]
    assert "flatpack_version" not in source and "flatpack_share" not in source["config"]
    assert _files(classic)["points.npy"] != fa["points.npy"]
