"""to_sequence, collate, AssemblyBatch and padding, and the torch Dataset over a packed store."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from spaformer.data.batch import pad_packed, unpad
from spaformer.data.loader import AssemblyDataset, collate, renumber_first_appearance, to_sequence
from spaformer.data.orders import assembly_order
from spaformer.data.store import DatasetFormatError, open_dataset

TABLE_ORDER = np.array([4, 3, 2, 0, 1])  # the table's diagonal order (test_orders)


def test_to_sequence_reorders_parts_and_remaps_contacts(table):
    s = to_sequence(table, TABLE_ORDER, index=7)
    assert np.array_equal(s.points, table.points[TABLE_ORDER])
    assert np.array_equal(s.poses, table.poses[TABLE_ORDER])
    assert np.array_equal(s.sym, table.sym[TABLE_ORDER])
    assert s.order.tolist() == [4, 3, 2, 0, 1] and s.index == 7 and s.shape_id == "table_0"
    # Part p sits in slot inv[p]: inv = [3, 4, 2, 1, 0]. Rows (0, j) and (j, 0) of the record become:
    assert s.contacts[:, :2].astype(int).tolist() == [
        [3, 4], [3, 2], [3, 1], [3, 0],  # (0, 1), (0, 2), (0, 3), (0, 4)
        [4, 3], [2, 3], [1, 3], [0, 3],  # (1, 0), (2, 0), (3, 0), (4, 0)
    ]
    # Contact points stay in their own part's frame.
    assert np.array_equal(s.contacts[:, 2:], table.contacts[:, 2:])
    # The input record is unchanged.
    assert table.contacts[:4, 0].tolist() == [0, 0, 0, 0]


def test_geo_ids_are_renumbered_by_first_appearance(table):
    # geo ids [0, 1, 1, 1, 1] in slot order [4, 3, 2, 0, 1] are [1, 1, 1, 0, 1] -> [0, 0, 0, 1, 0].
    assert to_sequence(table, TABLE_ORDER).geo_ids.tolist() == [0, 0, 0, 1, 0]
    assert renumber_first_appearance(np.array([5, 2, 5, 7])).tolist() == [0, 1, 0, 2]
    assert renumber_first_appearance(np.array([3])).tolist() == [0]


@pytest.fixture
def batch(table, hand):
    pair = hand.build(hand.touching_boxes(), "pair", "Box")
    samples = [to_sequence(table, TABLE_ORDER, 0), to_sequence(pair, np.array([1, 0]), 1)]
    return collate(samples), samples


def test_collate_packs_parts_and_offsets(batch):
    b, samples = batch
    assert b.batch_size == 2 and b.num_parts == 7
    assert b.part_offsets.tolist() == [0, 5, 7] and b.part_offsets.dtype == torch.long
    assert b.contact_offsets.tolist() == [0, 8, 10]
    assert b.points.shape == (7, 64, 3) and b.points.dtype == torch.float32
    assert torch.equal(b.points[5:], torch.from_numpy(samples[1].points))
    assert b.poses.shape == (7, 7) and b.sym.dtype == torch.bool and b.geo_ids.dtype == torch.long
    assert b.geo_ids.tolist() == [0, 0, 0, 1, 0, 0, 1]
    assert b.orders.tolist() == [4, 3, 2, 0, 1, 1, 0]
    # The pair's contacts (0, 1), (1, 0) swap slots; they stay local to their shape.
    assert b.contacts[8:, :2].tolist() == [[1, 0], [0, 1]]
    assert b.indices.tolist() == [0, 1] and b.shape_ids == ["table_0", "pair"]
    assert b.categories == ["Table", "Box"]


def test_batch_index_helpers(batch):
    b, _ = batch
    assert b.part_counts.tolist() == [5, 2]
    assert b.shape_index.tolist() == [0, 0, 0, 0, 0, 1, 1]
    assert b.position.tolist() == [0, 1, 2, 3, 4, 0, 1]
    assert b.shape_slices == [slice(0, 5), slice(5, 7)]  # the table's five slots, then the pair's two
    assert b.contact_shape_index.tolist() == [0] * 8 + [1] * 2
    moved = b.to("cpu")
    assert torch.equal(moved.points, b.points) and moved.shape_ids == b.shape_ids


def test_collate_of_nothing_is_an_error():
    with pytest.raises(ValueError, match="collate: no samples"):
        collate([])


def test_pad_packed_and_unpad_round_trip():
    x = torch.arange(21, dtype=torch.float32).reshape(7, 3)
    offsets = torch.tensor([0, 5, 5, 7])  # the middle shape is empty
    padded, mask = pad_packed(x, offsets, value=-1.0)
    assert padded.shape == (3, 5, 3)
    assert mask.tolist() == [[True] * 5, [False] * 5, [True, True, False, False, False]]
    assert torch.equal(padded[0], x[:5]) and torch.equal(padded[2, :2], x[5:])
    assert (padded[1] == -1).all() and (padded[2, 2:] == -1).all()
    assert torch.equal(unpad(padded, mask), x)
    wide, wide_mask = pad_packed(x, offsets, max_len=6)
    assert wide.shape == (3, 6, 3) and torch.equal(unpad(wide, wide_mask), x)


def test_pad_packed_rejects_bad_lengths():
    x = torch.zeros(7, 2)
    with pytest.raises(ValueError, match="max_len 3 is shorter than the longest entry"):
        pad_packed(x, torch.tensor([0, 5, 7]), max_len=3)
    with pytest.raises(ValueError, match="offsets end at 6 but x has 7 rows"):
        pad_packed(x, torch.tensor([0, 5, 6]))


# ---------------------------------------------------------------- the Dataset


def test_dataset_over_a_split(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    ds = AssemblyDataset(store, "train", order="top_to_bottom")
    assert len(ds) == 2 and ds.indices.tolist() == [0, 2]
    s = ds[0]
    a = store[0]
    assert s.order.tolist() == assembly_order(a, "top_to_bottom").tolist() == [0, 1, 2, 3, 4]
    assert s.index == 0 and s.shape_id == "table_a"
    batch = next(iter(DataLoader(ds, batch_size=2, collate_fn=collate)))
    assert batch.shape_ids == ["table_a", "pair_a"] and batch.part_offsets.tolist() == [0, 5, 7]


def test_dataset_filters_categories(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    assert AssemblyDataset(store, None, categories=["Box"]).indices.tolist() == [2, 3]
    with pytest.raises(ValueError, match=r"no shapes of category Chair \(has: Box, Table\)"):
        AssemblyDataset(store, None, categories=["Chair"])


def test_dataset_rejects_unknown_order_and_split(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    with pytest.raises(ValueError, match="unknown order pattern 'zigzag'"):
        AssemblyDataset(store, "train", order="zigzag")
    with pytest.raises(DatasetFormatError, match="no split 'holdout'"):
        AssemblyDataset(store, "holdout")


def test_random_order_is_fixed_per_seed(tiny_dataset_dir):
    store = open_dataset(tiny_dataset_dir)
    a = AssemblyDataset(store, None, order="random", seed=3)
    b = AssemblyDataset(store, None, order="random", seed=3)
    assert all(np.array_equal(a[i].order, b[i].order) for i in range(len(a)))
