"""Training mixes (spaformer.data.mixture): shares by weight, every shape once before any twice."""

from __future__ import annotations

import numpy as np
import pytest

from spaformer.data.loader import AssemblyDataset
from spaformer.data.mixture import DatasetMixture, allocate_counts
from spaformer.data.store import open_dataset


def test_counts_follow_the_weights_by_largest_remainder():
    assert allocate_counts(10, [1, 1, 1]) == [4, 3, 3]
    assert allocate_counts(100, [3, 1]) == [75, 25]
    assert allocate_counts(7, [0, 2]) == [0, 7]
    with pytest.raises(ValueError, match="weights"):
        allocate_counts(5, [0, 0])


def test_epochs_draw_by_weight_and_walk_each_dataset_without_repeats(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    a = AssemblyDataset(store, None)  # 4 shapes
    b = AssemblyDataset(store, "train")  # 2 shapes
    mix = DatasetMixture([a, b], [1, 1])
    assert len(mix) == 6 and mix[4].shape_id == b[0].shape_id
    epochs = [mix.epoch_indices(seed=0, epoch=e, shapes=4) for e in range(4)]
    for order in epochs:
        assert len(order) == 4 and (order < 4).sum() == 2 and (order >= 4).sum() == 2
    # Dataset a (4 shapes, 2 per epoch): epochs 0 and 1 together see each of its shapes once.
    first_pass = np.concatenate([o[o < 4] for o in epochs[:2]])
    assert sorted(first_pass.tolist()) == [0, 1, 2, 3]
    # The same (seed, epoch) gives the same epoch; another seed another.
    assert np.array_equal(mix.epoch_indices(0, 3, 4), epochs[3])
    assert any(not np.array_equal(mix.epoch_indices(1, e, 4), epochs[e]) for e in range(4))


def test_a_mixture_refuses_inconsistent_weights(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    with pytest.raises(ValueError, match="2 mix weights for 1"):
        DatasetMixture([AssemblyDataset(store, None)], [1, 2])
