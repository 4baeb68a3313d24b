import math

import pytest
import torch

from spaformer.models.pose_feedback import (
    feedback_features,
    feedback_pass_count,
    part_half_extents,
    random_shrink_factors,
    shrink_toward_centroid,
    with_feedback_passes,
)
from spaformer.models.spaformer import SPAFormer
from testkit.models import tiny_spaformer, trained_spaformer


def tiny(feedback_passes: int = 0, **kw) -> SPAFormer:
    return tiny_spaformer(feedback_passes=feedback_passes, **kw)


def trained(feedback_passes: int = 0, seed: int = 1, **kw) -> SPAFormer:
    return trained_spaformer(seed, feedback_passes=feedback_passes, **kw)


def test_feedback_features_by_hand():
    # a quarter turn about y: x -> -z, z -> x; the box of half-extents (1, 2, 3) then spans (3, 2, 1)
    half = math.sqrt(0.5)
    pose = torch.tensor([[1.0, 2.0, 3.0, half, 0.0, half, 0.0]])
    feats = feedback_features(pose, torch.tensor([[1.0, 2.0, 3.0]]))
    assert feats.shape == (1, 15)
    assert torch.allclose(feats[0, :3], torch.tensor([1.0, 2.0, 3.0]))
    rot = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    assert torch.allclose(feats[0, 3:12], rot.flatten(), atol=1e-6)
    assert torch.allclose(feats[0, 12:], torch.tensor([3.0, 2.0, 1.0]), atol=1e-6)


def test_part_half_extents_are_half_the_box_of_each_part():
    points = torch.tensor([[[0.0, 0.0, 0.0], [2.0, -1.0, 4.0], [1.0, 1.0, 1.0]]])
    assert torch.equal(part_half_extents(points), torch.tensor([[1.0, 1.0, 2.0]]))


def test_a_model_grown_by_feedback_passes_predicts_exactly_what_the_trained_one_did(make_batch):
    base = trained(0)
    torch.manual_seed(7)
    grown = tiny(2)
    state, had = with_feedback_passes(base.state_dict(), grown)
    grown.load_state_dict(state)
    assert had == 0 and feedback_pass_count(state) == 2
    batch = make_batch([3, 5, 2])
    with torch.no_grad():
        assert torch.allclose(grown(batch), base(batch), atol=1e-6)
    # the new passes copy the generator, and their embeddings start with a zero last layer
    qkv = "encoder.layers.0.attn.qkv.weight"
    assert torch.equal(state["feedback.1." + qkv], base.state_dict()[qkv])
    assert not state["feedback.0.embed.2.weight"].any() and not state["feedback.1.embed.2.bias"].any()


def test_the_feedback_changes_the_poses_once_it_has_learned_and_learns_from_the_first_update(make_batch):
    model = tiny(1).train()
    state, _ = with_feedback_passes(trained(0).state_dict(), model)
    model.load_state_dict(state)
    batch = make_batch([3, 4])
    model(batch).square().sum().backward()
    assert model.feedback[0].embed[2].weight.grad.abs().sum() > 0
    assert not any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.encoder.parameters())
    with torch.no_grad():
        before = model(batch)
        model.feedback[0].embed[2].weight.normal_()
        assert (model(batch) - before).abs().max() > 1e-3
    model.zero_grad()
    model(batch).square().sum().backward()  # now the first pass's poses matter, and it learns through them
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.encoder.parameters())


def test_feedback_options_are_checked():
    with pytest.raises(ValueError, match="feedback_passes needs the parallel generator"):
        tiny(1, generator="autoregressive")
    with pytest.raises(ValueError, match="feedback_passes must be an integer >= 0, got -1"):
        tiny(-1)
    with pytest.raises(ValueError, match="tensors this model lacks: feedback.1"):
        with_feedback_passes(trained(2).state_dict(), tiny(1))
    partial = {k: v for k, v in trained(0).state_dict().items() if not k.startswith("head.")}
    with pytest.raises(ValueError, match="lack head.mlp.0.weight, which feedback.0.head.mlp.0.weight starts"):
        with_feedback_passes(partial, tiny(1))  # a pass copies the head the weights lack


def test_shrink_toward_centroid_by_hand():
    # shape 0: parts at x = 0 and x = 2 (mean 1) and a padded row; factor 0.5 -> x = 0.5 and 1.5
    poses = torch.zeros(2, 3, 7)
    poses[..., 3] = 1.0
    poses[0, 0, :3] = torch.tensor([0.0, 4.0, 0.0])
    poses[0, 1, :3] = torch.tensor([2.0, 4.0, 0.0])
    poses[0, 2, :3] = torch.tensor([9.0, 9.0, 9.0])  # padding: left alone
    poses[1, :, :3] = torch.tensor([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, False], [True, True, True]])
    out = shrink_toward_centroid(poses, valid, torch.tensor([0.5, 1.0]))
    assert torch.allclose(out[0, :2, :3], torch.tensor([[0.5, 4.0, 0.0], [1.5, 4.0, 0.0]]))
    assert torch.equal(out[0, 2], poses[0, 2]) and torch.equal(out[1], poses[1])  # factor 1: unchanged
    assert torch.equal(out[..., 3:], poses[..., 3:])


def test_random_shrink_factors_leave_about_half_the_shapes_alone():
    torch.manual_seed(0)
    factors = random_shrink_factors(4000, 0.4, torch.device("cpu"))
    ones = (factors == 1).float().mean()
    assert 0.45 < ones < 0.55 and factors.min() >= 0.6 and factors.max() <= 1


def test_feedback_shrink_acts_in_training_only(make_batch):
    torch.manual_seed(3)
    model = tiny(1, feedback_shrink=0.5)
    state, _ = with_feedback_passes(trained(0).state_dict(), model)
    model.load_state_dict(state)
    with torch.no_grad():
        model.feedback[0].embed[2].weight.normal_()  # the pass now reads the poses it is fed
    plain = tiny(1)
    plain.load_state_dict(model.state_dict())
    batch = make_batch([3, 4, 5, 2])
    with torch.no_grad():
        assert torch.equal(model.eval()(batch), plain.eval()(batch))
        torch.manual_seed(0)
        shrunk = model.train()(batch)
        torch.manual_seed(0)
        assert not torch.allclose(shrunk, plain.train()(batch), atol=1e-4)
    with pytest.raises(ValueError, match="feedback_shrink needs feedback_passes >= 1"):
        tiny(0, feedback_shrink=0.3)
    with pytest.raises(ValueError, match=r"feedback_shrink must be in \[0, 1\), got 1.0"):
        tiny(1, feedback_shrink=1.0)
