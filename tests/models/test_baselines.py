"""The baselines (B-Global, B-LSTM, DGL, RGL-NET, vanilla transformer): interface, packed-set
operations by hand, order (in)dependence, and overfitting 8 tiny tables with the real loss and PA."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from spaformer.data.batch import AssemblyBatch
from spaformer.data.loader import collate, to_sequence
from spaformer.data.orders import assembly_order
from spaformer.models import available_models, build_model, make_model_config
from spaformer.models.baselines.common import group_max, instance_index, segment_max, shape_pairs
from spaformer.models.baselines.lstm import both_directions
from spaformer.models.pose_head import PoseHead
from spaformer.scoring.losses import LossWeights, assembly_loss
from spaformer.scoring.metrics import AssemblyMetrics, MetricConfig
from testkit.boxes import box_table

F = 64
TINY = {
    "global": dict(hidden_dim=F),
    "lstm": dict(hidden_dim=F // 2, head_dim=F),
    "dgl": dict(num_iterations=3),
    "rgl-net": dict(num_iterations=3, gru_hidden=F // 2),
    "vanilla-transformer": dict(d_model=F, num_heads=4, ffn_dim=2 * F, num_layers=2, dropout=0.0),
}
BASELINES = list(TINY)
ORDER_AWARE = {"lstm", "rgl-net"}


def tiny(name: str, **kw):
    torch.manual_seed(0)
    fields = {"max_parts": 8, "pointnet_widths": [32, F], "feature_dim": F, **TINY[name], **kw}
    return build_model(name, make_model_config(name, fields))


def randomize_heads(model):
    """Leave the identity init of the pose heads so that the outputs depend on the inputs."""
    torch.manual_seed(1)
    for module in model.modules():
        if isinstance(module, PoseHead):
            for p in module.parameters():
                torch.nn.init.normal_(p, std=0.3)


def batch_of(points, geo, counts) -> AssemblyBatch:
    t = len(geo)
    offsets = torch.tensor(np.concatenate([[0], np.cumsum(counts)]), dtype=torch.long)
    return AssemblyBatch(
        points=points, input_points=points, input_geo_ids=torch.as_tensor(geo),
        poses=torch.zeros(t, 7), geo_ids=torch.as_tensor(geo),
        sym=torch.zeros(t, 3, dtype=torch.bool), part_offsets=offsets, contacts=torch.zeros(0, 5),
        contact_offsets=torch.zeros(len(counts) + 1, dtype=torch.long),
        orders=torch.cat([torch.arange(c) for c in counts]), indices=torch.arange(len(counts)),
        shape_ids=[f"s{i}" for i in range(len(counts))], categories=["Chair"] * len(counts))


# ----------------------------------------------------------------------------- packed-set operations

def test_instance_index_counts_within_each_group_in_assembly_order():
    b = batch_of(torch.zeros(8, 4, 3), [0, 1, 1, 2, 1, 0, 0, 1], [5, 3])
    assert instance_index(b).tolist() == [0, 0, 1, 0, 2, 0, 1, 0]


def test_shape_pairs_are_all_ordered_pairs_within_each_shape():
    i, j = shape_pairs(torch.tensor([0, 2, 3]))
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)]


def test_group_max_pools_each_group_of_each_shape_separately():
    x = torch.tensor([[1.0, 5.0], [3.0, 2.0], [7.0, 0.0], [4.0, 4.0], [9.0, 9.0]])
    b = batch_of(torch.zeros(5, 4, 3), [0, 0, 1, 0, 0], [3, 2])  # shape 0: {0, 1}, {2}; shape 1: {3, 4}
    assert group_max(x, b).tolist() == [[3, 5], [3, 5], [7, 0], [9, 9], [9, 9]]
    assert segment_max(x, torch.tensor([0, 0, 0, 1, 1]), 2).tolist() == [[7, 5], [9, 9]]


def test_both_directions_puts_forward_and_backward_states_side_by_side():
    state = torch.arange(8.0).view(4, 1, 2)  # 2 layers x 2 directions, B = 1, H = 2
    assert both_directions(state).tolist() == [[[0, 1, 2, 3]], [[4, 5, 6, 7]]]


# ----------------------------------------------------------------------------- interface

def test_every_baseline_is_registered():
    assert set(BASELINES) <= set(available_models())


@pytest.mark.parametrize("name", BASELINES)
def test_one_unit_pose_per_part_identity_at_init(make_batch, name):
    batch = make_batch([3, 5])
    out = tiny(name)(batch)
    assert out.shape == (8, 7)
    assert torch.allclose(out[:, 3:], torch.tensor([1.0, 0, 0, 0]).expand(8, 4))
    assert torch.allclose(out[:, :3], torch.zeros(8, 3))


@pytest.mark.parametrize("name", BASELINES)
def test_quaternions_are_unit_with_nonnegative_w(make_batch, name):
    model = tiny(name)
    randomize_heads(model)
    q = model.predict(make_batch([4, 6], seed=2))[:, 3:]
    assert torch.allclose(q.norm(dim=-1), torch.ones(10), atol=1e-5)
    assert bool((q[:, 0] >= 0).all())
    assert not torch.allclose(q, torch.tensor([1.0, 0, 0, 0]).expand(10, 4), atol=1e-3)


@pytest.mark.parametrize("name", BASELINES)
def test_a_shape_gets_the_same_poses_whatever_else_is_in_the_batch(make_batch, name):
    model = tiny(name)
    randomize_heads(model)
    model.eval()
    alone = make_batch([4], seed=1)
    both = make_batch([4, 7], seed=1)
    both.points[:4], both.geo_ids[:4] = alone.points, alone.geo_ids
    first = model.predict(both)[:4]
    assert torch.allclose(model.predict(alone), first, atol=1e-5)
    later = make_batch([6, 4], seed=1)  # the same shape second, after a larger one
    later.points[6:], later.geo_ids[6:] = alone.points, alone.geo_ids
    assert torch.allclose(model.predict(later)[6:], first, atol=1e-5)


@pytest.mark.parametrize("name", BASELINES)
def test_only_the_sequence_models_depend_on_the_assembly_order(make_batch, name):
    """Swap two pairs of parts of different groups (every part keeps its rank in its group): set
    models give the same poses, permuted; the LSTM and RGL-NET read the new order."""
    model = tiny(name)
    randomize_heads(model)
    model.eval()
    batch = make_batch([5])  # groups [0, 0, 1, 1, 2]
    perm = torch.tensor([2, 3, 0, 1, 4])
    swapped = make_batch([5])
    swapped.points, swapped.geo_ids = batch.points[perm], batch.geo_ids[perm]
    swapped.input_points, swapped.input_geo_ids = batch.input_points[perm], batch.input_geo_ids[perm]
    same = torch.allclose(model.predict(swapped), model.predict(batch)[perm], atol=1e-5)
    assert same is (name not in ORDER_AWARE)


def test_dgl_iterates_the_configured_number_of_times(make_batch):
    model = tiny("dgl", num_iterations=4)
    randomize_heads(model)
    steps = model.iterate(make_batch([3, 4]))
    assert len(steps) == 4 and all(s.shape == (7, 7) for s in steps)
    assert torch.equal(steps[-1], model(make_batch([3, 4])))


@pytest.mark.parametrize("name", BASELINES)
def test_too_many_parts_is_a_clear_error(make_batch, name):
    with pytest.raises(ValueError, match="at most 8"):
        tiny(name)(make_batch([9]))


@pytest.mark.parametrize(("name", "field"), [("global", "hidden_dim"), ("lstm", "num_layers"),
                                             ("dgl", "num_iterations"), ("rgl-net", "gru_hidden"),
                                             ("dgl", "feature_dim")])
def test_bad_sizes_are_errors_naming_the_field(name, field):
    with pytest.raises(ValueError, match=field):
        make_model_config(name, {field: 0})


def test_the_vanilla_transformer_refuses_encodings():
    cfg = make_model_config("vanilla-transformer", {})
    assert not (cfg.order_encoding or cfg.symmetry_encoding or cfg.relation_encoding)
    with pytest.raises(ValueError, match="order_encoding.*'spaformer'"):
        make_model_config("vanilla-transformer", {"order_encoding": True})


# ----------------------------------------------------------------------------- overfitting 8 shapes

@pytest.fixture(scope="module")
def eight_tables() -> AssemblyBatch:
    # 64 points per part: at 32, the chamfer between a table top's points and the same points
    # turned by its 180-degree symmetry is already ~0.01, the PA threshold.
    rng = np.random.default_rng(0)
    shapes = [box_table(rng, i, 64) for i in range(8)]
    return collate([to_sequence(a, assembly_order(a, "diagonal"), i) for i, a in enumerate(shapes)])


def train_pa(model, batch: AssemblyBatch, max_steps: int, target: float = 100.0, lr: float = 3e-3,
             ) -> tuple[float, int]:
    """Adam on the whole batch with the training loss until training-set PA >= target (checked
    every 25 steps in eval mode) or max_steps; returns (PA, steps)."""
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    pa = 0.0
    for step in range(1, max_steps + 1):
        model.train()
        loss = assembly_loss(model(batch), batch, LossWeights(), match_points=16)["total"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % 25 == 0:
            model.eval()
            metrics = AssemblyMetrics(MetricConfig(match_points=None))
            metrics.update(batch, model.predict(batch))
            pa = metrics.compute()["overall"]["PA"]
            if pa >= target:
                return pa, step
    return pa, max_steps


# (learning rate, step budget): the steps measured to PA 100 (docs/baselines.md: 150, 225, 300,
# 800, 125) with a margin of 1.5x or more.
OVERFIT = {"global": (5e-3, 300), "lstm": (5e-3, 400), "dgl": (2e-3, 500), "rgl-net": (3e-3, 1200),
           "vanilla-transformer": (3e-3, 300)}


def distinct_parts(batch: AssemblyBatch) -> AssemblyBatch:
    """The first part of every geometric group of every shape (for a table: the top and one leg)."""
    keep = instance_index(batch) == 0
    counts = torch.bincount(batch.shape_index[keep], minlength=batch.batch_size)
    offsets = torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum(counts, 0)])
    return replace(batch, points=batch.points[keep], input_points=batch.input_points[keep],
                   input_geo_ids=batch.input_geo_ids[keep], poses=batch.poses[keep], geo_ids=batch.geo_ids[keep],
                   sym=batch.sym[keep], orders=batch.orders[keep], part_offsets=offsets,
                   contacts=torch.zeros(0, 5), contact_offsets=torch.zeros_like(batch.contact_offsets))


@pytest.mark.parametrize("name", BASELINES)
def test_identical_parts_get_different_poses_unless_nothing_tells_them_apart(make_batch, name):
    """The instance encoding (and, for the sequence models, the order) separates two parts with
    the very same points; the vanilla transformer has no such signal, by design."""
    model = tiny(name)
    randomize_heads(model)
    model.eval()
    batch = make_batch([5])  # slots 0 and 1 form a group
    batch.points[1] = batch.points[0]
    pred = model.predict(batch)
    assert torch.allclose(pred[0], pred[1], atol=1e-6) is (name == "vanilla-transformer")


@pytest.mark.parametrize("name", BASELINES)
def test_each_baseline_overfits_eight_tables(eight_tables, name):
    """Training-set PA reaches 100 within the step budget. The vanilla transformer cannot tell a
    table's four identical legs apart (see the test above): it is trained on the parts it can
    separate, the top and one leg of each table."""
    batch = distinct_parts(eight_tables) if name == "vanilla-transformer" else eight_tables
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        lr, budget = OVERFIT[name]
        pa, steps = train_pa(tiny(name), batch, budget, lr=lr)
    finally:
        torch.set_num_threads(threads)
    assert pa == 100.0, f"{name}: training-set PA {pa:.1f} after {steps} steps"
