"""The model's input (spaformer.data.inputs): point subsets, geometry-only groups, jitter, and the
promise that a shape gives the same input from the dataset and from ``assemble``'s path."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spaformer.data.inputs import InputConfig, input_groups, model_inputs, point_subset, shape_seed
from spaformer.data.loader import to_sequence
from spaformer.data.orders import assembly_order
from spaformer.data.record import BuildConfig, build_assembly

TABLE_ORDER = np.array([4, 3, 2, 0, 1])


def test_subset_draws_distinct_points_of_each_part():
    idx = point_subset(3, 10, 4, np.random.default_rng(0))
    assert idx.shape == (3, 4)
    assert all(len(set(row)) == 4 and min(row) >= 0 and max(row) < 10 for row in idx.tolist())
    assert point_subset(3, 10, None, np.random.default_rng(0)) is None
    assert point_subset(3, 10, 10, np.random.default_rng(0)) is None
    # More points than stored: all stored points, then repeats.
    more = point_subset(2, 3, 5, np.random.default_rng(0))
    assert more[:, :3].tolist() == [[0, 1, 2], [0, 1, 2]] and more.max() < 3


def test_groups_ignore_labels_and_follow_the_box_extents(table):
    # The model's groups use the extents alone: the top (1, 0.6, 0.05) is alone, the four legs
    # (0.7, 0.06, 0.04) are one group.
    groups = input_groups(table.points[TABLE_ORDER])  # slots: leg, leg, leg, top, leg
    assert groups.tolist() == [0, 0, 0, 1, 0]
    relabelled = build_assembly(list(table.assembled_points()), shape_id="t", category="Table",
                                sem_labels=["top", "a", "b", "c", "d"], config=BuildConfig(n_points=64))
    assert len(set(relabelled.geo_ids.tolist())) == 5  # the benchmark's groups split on labels ...
    seq = to_sequence(relabelled, assembly_order(relabelled))
    assert len(set(seq.input_geo_ids.tolist())) == 2  # ... the model's do not


def test_jitter_moves_only_the_models_points(table):
    cfg = InputConfig(points=16, jitter=0.01)
    got = model_inputs(table.points, cfg, [3], range(5))
    assert got.points.shape == got.subset.shape == (5, 16, 3)
    noise = got.points - got.subset
    assert 0.005 < noise.std() < 0.015
    # The subset holds stored points of the same part.
    for part, sub in zip(table.points, got.subset, strict=True):
        assert np.isin(sub.view([("", sub.dtype)] * 3), part.view([("", part.dtype)] * 3)).all()


def test_the_fixed_subset_depends_on_the_shape_id_and_resampling_on_the_epoch(table):
    a = to_sequence(table, TABLE_ORDER, inputs=InputConfig(points=8))
    b = to_sequence(table, TABLE_ORDER, inputs=InputConfig(points=8))
    assert np.array_equal(a.input_points, b.input_points)
    e0, e1 = shape_seed(0, "table_0", 0), shape_seed(0, "table_0", 1)
    c0 = to_sequence(table, TABLE_ORDER, inputs=InputConfig(points=8, resample=True), seed_key=e0)
    c1 = to_sequence(table, TABLE_ORDER, inputs=InputConfig(points=8, resample=True), seed_key=e1)
    assert not np.array_equal(c0.input_points, c1.input_points)
    # A part gets the same points in any assembly order (its key is its record index).
    other = to_sequence(table, np.arange(5), inputs=InputConfig(points=8))
    assert np.array_equal(other.input_points[TABLE_ORDER], a.input_points)
    # Training keeps the model's subset as the loss points; evaluation keeps every stored point.
    train = to_sequence(table, TABLE_ORDER, inputs=InputConfig(points=8), keep_stored_points=False)
    assert train.points.shape == (5, 8, 3) and a.points.shape == (5, 64, 3)


def test_bad_input_configs_are_refused():
    with pytest.raises(ValueError, match="points per part"):
        InputConfig(points=0)
    with pytest.raises(ValueError, match="jitter"):
        InputConfig(jitter=-1.0)


def _skewed_blob(rng: np.random.Generator, n: int = 64) -> np.ndarray:
    """A cloud with distinct principal extents and skew along every axis (a unique canonical frame)."""
    return rng.exponential(size=(n, 3)) * np.array([1.0, 0.5, 0.25])


def test_the_model_input_is_the_same_from_the_dataset_and_from_part_files_in_random_poses():
    """A shape's parts, each moved by a random rigid motion and the whole scaled (what a user's part
    files are), rebuilt as ``assemble`` does (build_assembly without labels, then to_sequence): the
    model gets the same points (up to float rounding) and the same groups as from the dataset,
    whose groups used labels."""
    rng = np.random.default_rng(5)
    blob = _skewed_blob(rng)
    parts = [blob, blob + [2.0, 0, 0], _skewed_blob(rng) * 0.6 + [0, 1.5, 0]]  # two copies + another
    record = build_assembly(parts, shape_id="s", category="Chair", sem_labels=["leg", "arm", "seat"],
                            config=BuildConfig(n_points=64))
    assert record.geo_ids.tolist() == [0, 1, 2]  # the labels split the copies
    world = record.assembled_points().astype(np.float64)
    files = []
    for part in world:
        r = Rotation.random(random_state=rng).as_matrix()
        files.append((part @ r.T + rng.normal(size=3)) * 3.7)
    user = build_assembly(files, shape_id="assemble", category="object", config=BuildConfig(n_points=64))
    cfg = InputConfig(points=16)
    order = np.array([2, 0, 1])
    seed = shape_seed(0, "any")
    from_data = to_sequence(record, order, inputs=cfg, seed_key=seed)
    from_files = to_sequence(user, order, inputs=cfg, seed_key=seed)
    assert from_data.input_geo_ids.tolist() == from_files.input_geo_ids.tolist() == [0, 1, 1]
    assert np.abs(from_data.input_points - from_files.input_points).max() < 1e-4
