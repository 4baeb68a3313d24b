"""The order predictor: tie-aware ListMLE by hand, permutation equivariance, it learns an order."""

from __future__ import annotations

import math

import numpy as np
import torch

from spaformer.data.reorder import reorder_batch
from spaformer.models.order_predictor import OrderPredictor, OrderPredictorConfig, tied_listmle

TINY = OrderPredictorConfig(max_parts=6, pointnet_widths=(8, 16), feature_dim=16, d_model=16, num_layers=1,
                            num_heads=2, ffn_dim=32)


def test_tied_listmle_by_hand():
    mask = torch.ones(1, 2, dtype=torch.bool)
    eye = torch.eye(2, dtype=torch.bool)[None]
    # no ties, scores (0, 0): step 0 picks 1 of 2 -> log 2; step 1 is certain
    assert math.isclose(tied_listmle(torch.zeros(1, 2), eye, mask).item(), math.log(2), rel_tol=1e-6)
    # scores (a, b) = (1, 3): -log(e^1 / (e^1 + e^3)) = log(1 + e^2)
    assert math.isclose(tied_listmle(torch.tensor([[1.0, 3.0]]), eye, mask).item(), math.log(1 + math.e ** 2),
                        rel_tol=1e-6)
    # the two parts tied: either may come first -> no loss whatever the scores
    assert tied_listmle(torch.tensor([[1.0, 3.0]]), torch.ones(1, 2, 2, dtype=torch.bool), mask).item() == 0.0
    # a padded slot changes nothing
    mask3 = torch.tensor([[True, True, False]])
    eye3 = torch.eye(3, dtype=torch.bool)[None]
    assert math.isclose(tied_listmle(torch.tensor([[1.0, 3.0, 50.0]]), eye3, mask3).item(),
                        math.log(1 + math.e ** 2), rel_tol=1e-6)


def test_scores_follow_the_parts_not_their_slots(make_batch):
    torch.manual_seed(0)
    model = OrderPredictor(TINY).eval()
    batch = make_batch([4, 3], n_points=16)
    perms = [np.array([2, 0, 3, 1]), np.array([1, 2, 0])]
    moved = reorder_batch(batch, perms)
    with torch.no_grad():
        s, s_moved = model(batch), model(moved)
    gather = torch.from_numpy(np.concatenate([perms[0], perms[1] + 4]))
    torch.testing.assert_close(s_moved, s[gather], atol=1e-5, rtol=0)
    # the predicted orders name the same parts (through the source indices)
    for b, (o, o_moved) in enumerate(zip(model.predict_orders(batch), model.predict_orders(moved), strict=True)):
        off = [0, 4][b]
        src = batch.orders[off:off + len(o)].numpy()
        src_moved = moved.orders[off:off + len(o)].numpy()
        assert src[o].tolist() == src_moved[o_moved].tolist()


def test_it_learns_an_order_from_part_sizes(make_batch):
    """Target: slots sorted by decreasing size; 60 Adam steps reach Kendall tau 1 on 4 shapes."""
    torch.manual_seed(0)
    batch = make_batch([4, 4, 5, 3], n_points=16, seed=1)
    scale = torch.cat([torch.linspace(2.0, 0.5, int(c)) for c in batch.part_counts])
    points = batch.input_points * scale[:, None, None]
    batch.input_points = batch.points = points
    batch.input_geo_ids = torch.cat([torch.arange(int(c)) for c in batch.part_counts])  # all distinct
    model = OrderPredictor(TINY)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(60):
        loss = model.training_loss(model(batch), batch)["total"]
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.2 * first
    summary = model.validation_summary([batch])
    assert summary == {"kendall_tau": 1.0, "exact_match": 100.0}


def test_member_ranks_by_hand():
    from spaformer.models.order_predictor import member_ranks

    # parts 0, 2, 3 one group, part 1 alone; keys 5, 0, 1, 5 -> in the group: 2 (key 1) < 0 < 3 (tie, slot)
    ids = torch.tensor([[0, 1, 0, 0]])
    same = ids[:, :, None] == ids[:, None, :]
    mask = torch.ones(1, 4, dtype=torch.bool)
    ranks = member_ranks(same, torch.tensor([[5.0, 0.0, 1.0, 5.0]], dtype=torch.float64), mask)
    assert ranks.tolist() == [[1, 0, 0, 2]]
