import pytest
import torch

from spaformer.models.pose_hypotheses import (
    COPY_NOISE,
    chosen_poses,
    hypothesis_count,
    shape_logits,
    with_hypotheses,
)
from spaformer.models.spaformer import SPAFormer
from testkit.models import tiny_spaformer, trained_spaformer


def tiny(hypotheses: int = 1, **kw) -> SPAFormer:
    return tiny_spaformer(hypotheses=hypotheses, **kw)


def trained(hypotheses: int = 1, seed: int = 1, **kw) -> SPAFormer:
    return trained_spaformer(seed, hypotheses=hypotheses, **kw)


def test_shape_logits_average_the_real_parts_only():
    # shape 0: parts with logits (1, 3) and (3, 5), a padded row of 100s; shape 1: one part (0, -2)
    out = torch.zeros(2, 3, 2, 8)
    out[0, 0, :, 7] = torch.tensor([1.0, 3.0])
    out[0, 1, :, 7] = torch.tensor([3.0, 5.0])
    out[0, 2, :, 7] = 100.0
    out[1, 0, :, 7] = torch.tensor([0.0, -2.0])
    mask = torch.tensor([[True, True, False], [True, False, False]])
    assert torch.equal(shape_logits(out, mask), torch.tensor([[2.0, 4.0], [0.0, -2.0]]))


def test_chosen_poses_are_each_shapes_most_confident_hypothesis_and_the_first_of_equals():
    out = torch.zeros(2, 2, 3, 8)
    for k in range(3):
        out[:, :, k, 0] = float(k + 1)  # hypothesis k puts every part at x = k + 1
    out[0, :, 2, 7] = 1.0  # shape 0 is surest of hypothesis 2; shape 1 rates them all alike
    mask = torch.ones(2, 2, dtype=torch.bool)
    chosen = chosen_poses(out, mask)
    assert chosen.shape == (2, 2, 7)
    assert torch.equal(chosen[0, :, 0], torch.tensor([3.0, 3.0]))
    assert torch.equal(chosen[1, :, 0], torch.tensor([1.0, 1.0]))


def test_a_model_grown_by_hypotheses_predicts_exactly_what_the_trained_one_did(make_batch):
    base = trained(1)
    grown = tiny(3)
    state, had = with_hypotheses(base.state_dict(), grown)
    grown.load_state_dict(state)
    assert had == 1 and hypothesis_count(state) == 3
    batch = make_batch([3, 5, 2])
    with torch.no_grad():
        assert torch.equal(grown(batch), base(batch))
        every = grown.train()(batch)  # (T, K, 8) in training: all hypotheses and their logits
        first = base.train()(batch)  # (batch statistics in the PointNet's norms, both)
    assert every.shape == (batch.num_parts, 3, 8)
    assert torch.allclose(every[:, 0, :7], first, atol=1e-6)
    assert not every[..., 7].any()  # the confidence head starts at zero: all alike
    # the copies are the trained head, perturbed by about COPY_NOISE of each tensor's spread
    w, copy = base.state_dict()["head.mlp.0.weight"], state["hypotheses.heads.1.mlp.0.weight"]
    ratio = float((copy - w).std() / w.std())
    assert 0.5 * COPY_NOISE < ratio < 1.5 * COPY_NOISE
    assert not torch.equal(state["hypotheses.heads.0.mlp.0.weight"], copy)  # each copy its own noise
    assert (every[:, 1, :7] - every[:, 0, :7]).abs().max() > 0


def test_the_confidence_head_learns_without_moving_the_encoder(make_batch):
    model = tiny(2).train()
    batch = make_batch([3, 4])
    model(batch)[..., 7].sum().backward()
    assert model.hypotheses.confidence[-1].weight.grad.abs().sum() > 0
    assert all(p.grad is None or not p.grad.any() for p in model.encoder.parameters())


def test_hypothesis_options_are_checked():
    with pytest.raises(ValueError, match="hypotheses > 1 needs the parallel generator"):
        tiny(2, generator="autoregressive")
    with pytest.raises(ValueError, match="hypotheses > 1 and feedback_passes cannot be combined"):
        tiny(2, feedback_passes=1)
    with pytest.raises(ValueError, match="hypotheses must be an integer >= 1, got 0"):
        tiny(0)
    assert not hasattr(tiny(1), "hypotheses")  # one hypothesis: the paper's model, no extra weight
    with pytest.raises(ValueError, match="tensors this model lacks: hypotheses.heads.1"):
        with_hypotheses(trained(3).state_dict(), tiny(2))
