"""Part merging (spaformer.data.augment): fusions follow contacts, and a merged shape is a valid
record whose GT poses put every point back where it was in the original shape."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spaformer.data.augment import (
    MergeConfig,
    choose_fusions,
    merge_parts,
    merge_touching_parts,
    merged_to_source,
    touching_pairs,
)
from spaformer.data.loader import AssemblyDataset
from spaformer.geometry.rotation import apply_pose


def test_touching_pairs_of_the_table_are_the_top_with_each_leg(table):
    # Each leg touches the top at one corner and no other leg (conftest's table).
    assert touching_pairs(table).tolist() == [[0, 1], [0, 2], [0, 3], [0, 4]]


def test_fusions_join_only_touching_parts_and_respect_the_size_limit():
    pairs = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])  # a chain of 6 parts
    for seed in range(20):
        fused = choose_fusions(6, pairs, np.random.default_rng(seed), max_members=2)
        assert fused.max() + 1 >= 4  # 6 // 3 = 2 joins at most
        for k in range(fused.max() + 1):
            members = np.flatnonzero(fused == k)
            assert len(members) <= 2
            if len(members) == 2:  # joined parts touch: consecutive in the chain
                assert members[1] - members[0] == 1
        assert fused[0] == 0 and list(fused) == sorted(fused)  # numbered by first member
    assert choose_fusions(3, np.zeros((0, 2), np.int64), np.random.default_rng(0)).tolist() == [0, 1, 2]


def test_a_merged_shape_is_valid_and_its_gt_poses_reassemble_the_original_points(table):
    fused = np.array([0, 0, 1, 2, 3])  # the top with leg 1
    merged = merge_parts(table, fused)
    merged.validate()
    assert merged.num_parts == 4 and merged.num_points == table.num_points
    assert merged.sem_labels == ("leg+top", "leg", "leg", "leg")
    # The three remaining legs are still one group; the top+leg part is alone.
    assert merged.geo_ids.tolist() == [0, 1, 1, 1]
    original = table.assembled_points().astype(np.float64)
    posed = apply_pose(torch.from_numpy(merged.poses).double(), torch.from_numpy(merged.points).double()).numpy()
    back = merged_to_source(merged, posed)
    # Every point of fused part k is a point of one of its members, where it was (float32 rounding).
    for k in range(merged.num_parts):
        pool = original[np.flatnonzero(fused == k)].reshape(-1, 3)
        d = np.linalg.norm(back[k][:, None] - pool[None], axis=-1).min(axis=1)
        assert d.max() < 1e-5
    # The fused top+leg touches the other three legs (at the top's corners); legs touch nothing else.
    assert touching_pairs(merged).tolist() == [[0, 1], [0, 2], [0, 3]]


def test_nothing_to_fuse_returns_the_record_itself(table):
    assert merge_parts(table, np.arange(5)) is table
    assert merge_touching_parts(table.__class__(**{**table.__dict__, "contacts": np.zeros((0, 5), np.float32)}),
                                np.random.default_rng(0)).num_parts == 5


def test_the_dataset_merges_with_its_probability_and_the_same_way_every_time(tiny_dataset_dir):
    from spaformer.data.store import open_dataset

    store = open_dataset(tiny_dataset_dir)
    never = AssemblyDataset(store, "train", merge=MergeConfig(probability=0.0))
    always = AssemblyDataset(store, "train", merge=MergeConfig(probability=1.0))
    fewer = [len(always[i].points) < len(never[i].points) for i in range(len(never))]
    assert any(fewer)
    again = AssemblyDataset(store, "train", merge=MergeConfig(probability=1.0))
    assert all(np.array_equal(always[i].points, again[i].points) for i in range(len(never)))
    with pytest.raises(ValueError, match="given"):
        AssemblyDataset(store, "train", order="given", merge=MergeConfig(probability=0.5))
    with pytest.raises(ValueError, match="probability"):
        MergeConfig(probability=1.5)
