"""reorder_batch gives what the loader gives for the new order; unpermute undoes it."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import torch

from spaformer.data.loader import collate, to_sequence
from spaformer.data.orders import assembly_order
from spaformer.data.reorder import input_order, reorder_batch, unpermute


def test_reorder_matches_the_loader(tiny_shapes):
    shapes = tiny_shapes[:3]
    firsts = [assembly_order(a, "diagonal") for a in shapes]
    batch = collate([to_sequence(a, o) for a, o in zip(shapes, firsts, strict=True)])
    rng = np.random.default_rng(0)
    perms = [rng.permutation(a.num_parts) for a in shapes]
    got = reorder_batch(batch, perms)
    want = collate([to_sequence(a, o[p]) for a, o, p in zip(shapes, firsts, perms, strict=True)])
    assert any(len(s.contacts) for s in shapes)  # the contacts' remapping is exercised
    for f in fields(want):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if isinstance(b, torch.Tensor):
            torch.testing.assert_close(a, b, rtol=0, atol=0, msg=f.name)
        else:
            assert a == b, f.name
    # the table's four identical legs: group ids renumbered by first appearance in the new order
    assert got.geo_ids[: shapes[0].num_parts].tolist()[0] == 0


def test_unpermute_and_input_order(tiny_shapes):
    a = tiny_shapes[0]
    order = assembly_order(a, "diagonal")
    batch = collate([to_sequence(a, order)])
    # input_order puts the slots back in stored part order
    back = reorder_batch(batch, input_order(batch))
    assert back.orders.tolist() == list(range(a.num_parts))
    perm = [np.roll(np.arange(a.num_parts), 1)]
    values = torch.arange(a.num_parts, dtype=torch.float32)[:, None] * 10  # row k of the reordered batch
    out = unpermute(values, perm, batch.part_offsets)
    # reordered slot k held old slot perm[k], so old slot perm[k] gets row k
    assert out[perm[0], 0].tolist() == values[:, 0].tolist()
