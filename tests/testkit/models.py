"""A tiny SPAFormer for model tests (milliseconds per forward), fresh or with 'trained' weights."""

from __future__ import annotations

import torch

from spaformer.models.spaformer import SPAFormer, SPAFormerConfig

TINY_MODEL = dict(max_parts=8, pointnet_widths=(16, 32), feature_dim=32, d_model=32, num_layers=1,
                  num_heads=4, ffn_dim=64, dropout=0.0)


def tiny_spaformer(**overrides) -> SPAFormer:
    """A fresh tiny SPAFormer in eval mode; ``overrides`` replace entries of :data:`TINY_MODEL`."""
    return SPAFormer(SPAFormerConfig(**{**TINY_MODEL, **overrides})).eval()


def trained_spaformer(seed: int = 1, **overrides) -> SPAFormer:
    """A tiny SPAFormer whose weights are far from any fresh initialisation (every tensor perturbed
    by 0.3 N(0, 1), seeded), standing in for trained weights in tests of growing a model."""
    torch.manual_seed(seed)
    model = tiny_spaformer(**overrides)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model
