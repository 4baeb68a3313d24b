"""The PointNet encoder's fused last layer + max-pool equals the plain path (values, gradients,
batch-norm running statistics), in training and in eval mode."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from torch import nn

from spaformer.engine.config import TrainConfig
from spaformer.engine.speed import configure_step
from spaformer.models import build_model
from spaformer.models.pointnet import PointNetEncoder, linear_bn_relu_max
from spaformer.models.spaformer import SPAFormerConfig
from spaformer.scoring.losses import assembly_loss


def twin_encoders(seed: int = 0) -> tuple[PointNetEncoder, PointNetEncoder]:
    """A plain encoder and a fused copy; half the last batch norm's scales negative (the min path)."""
    torch.manual_seed(seed)
    plain = PointNetEncoder((8, 16, 32), 12)
    with torch.no_grad():
        plain.point_mlp[-2].weight.uniform_(-1.5, 1.5)
        plain.point_mlp[-2].bias.uniform_(-0.5, 0.5)
    fused = copy.deepcopy(plain)
    fused.fused_pool = True
    return plain, fused


def assert_same_grads(a: nn.Module, b: nn.Module) -> None:
    scale = max(float(p.grad.abs().max()) for p in a.parameters())
    for (name, p), q in zip(a.named_parameters(), b.parameters(), strict=True):
        torch.testing.assert_close(q.grad, p.grad, rtol=1e-4, atol=1e-5 * scale, msg=name)


@pytest.mark.parametrize("mode", ["train", "eval"])
def test_fused_pool_equals_the_plain_path(mode, monkeypatch):
    import spaformer.models.pointnet as pointnet

    monkeypatch.setattr(pointnet, "CHUNK_POINTS", 64)  # 7 parts of 20 points: chunks of 3, 3, 1 parts
    plain, fused = twin_encoders()
    assert (plain.point_mlp[-2].weight < 0).any() and (plain.point_mlp[-2].weight > 0).any()
    # parts far apart, so that the chunks' means differ (the combined variance needs their spread)
    points = torch.randn(7, 20, 3, generator=torch.Generator().manual_seed(1)) + torch.arange(7.0)[:, None, None]
    for _ in range(2):  # the second step sees running statistics moved by the first
        getattr(plain, mode)()
        getattr(fused, mode)()
        out_plain, out_fused = plain(points), fused(points)
        torch.testing.assert_close(out_fused, out_plain, rtol=1e-5, atol=1e-6)
        (out_plain ** 2).sum().backward()
        (out_fused ** 2).sum().backward()
        assert_same_grads(plain, fused)
        for (name, a), b in zip(plain.named_buffers(), fused.buffers(), strict=True):
            torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-7, msg=name)
        plain.zero_grad()
        fused.zero_grad()
    if mode == "train":
        assert int(fused.point_mlp[-2].num_batches_tracked) == 2


def test_fused_pool_by_hand():
    # One part, three points whose linear output is 0, 1, 2: batch mean 1, biased variance 2/3.
    # A batch-norm scale of -1 makes the smallest z the largest output: (1 - 0) / sqrt(2/3 + eps).
    linear, bn = nn.Linear(1, 1), nn.BatchNorm1d(1)
    with torch.no_grad():
        linear.weight.fill_(1.0)
        linear.bias.zero_()
        bn.weight.fill_(-1.0)
    pooled = linear_bn_relu_max(torch.tensor([[[0.0], [1.0], [2.0]]]), linear, bn, chunk_points=2)
    assert pooled.item() == pytest.approx(1 / math.sqrt(2 / 3 + bn.eps), rel=1e-6)
    # Running statistics: 0.9 * (0, 1) + 0.1 * (mean 1, unbiased variance 1).
    assert bn.running_mean.item() == pytest.approx(0.1)
    assert bn.running_var.item() == pytest.approx(1.0)


def test_spaformer_loss_and_gradients_are_the_same_with_the_fused_pool(make_batch, monkeypatch):
    import spaformer.models.pointnet as pointnet

    monkeypatch.setattr(pointnet, "CHUNK_POINTS", 40)  # several chunks
    torch.manual_seed(0)
    cfg = SPAFormerConfig(pointnet_widths=(8, 16), feature_dim=16, d_model=16, num_layers=1, num_heads=2,
                          ffn_dim=32, dropout=0.0)
    plain = build_model("spaformer", cfg)
    fused = copy.deepcopy(plain)
    settings = configure_step(fused, TrainConfig(fused_pointnet_pool=True, bf16=False), torch.device("cpu"))
    assert settings.fused_pointnet_pool and fused.tokenizer.encoder.fused_pool
    assert not plain.tokenizer.encoder.fused_pool
    batch = make_batch([3, 5, 2], n_points=16)
    losses = []
    for model in (plain, fused):
        loss = assembly_loss(model(batch), batch, match_points=8)["total"]
        loss.backward()
        losses.append(float(loss.detach()))
    assert losses[1] == pytest.approx(losses[0], rel=1e-5)
    assert_same_grads(plain, fused)
