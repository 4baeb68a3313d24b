"""Tiny random batches for model tests (no dataset on disk needed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spaformer.data.batch import AssemblyBatch


def random_batch(part_counts: list[int], n_points: int = 16, seed: int = 0) -> AssemblyBatch:
    g = torch.Generator().manual_seed(seed)
    t = sum(part_counts)
    offsets = torch.tensor(np.concatenate([[0], np.cumsum(part_counts)]), dtype=torch.long)
    geo = torch.cat([torch.arange(c) // 2 for c in part_counts])
    q = torch.randn(t, 4, generator=g)
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    points = torch.randn(t, n_points, 3, generator=g)
    return AssemblyBatch(
        points=points,
        input_points=points,
        input_geo_ids=geo,
        poses=torch.cat([torch.randn(t, 3, generator=g), q], dim=1),
        geo_ids=geo,
        sym=torch.zeros(t, 3, dtype=torch.bool),
        part_offsets=offsets,
        contacts=torch.zeros(0, 5),
        contact_offsets=torch.zeros(len(part_counts) + 1, dtype=torch.long),
        orders=torch.cat([torch.arange(c) for c in part_counts]),
        indices=torch.arange(len(part_counts)),
        shape_ids=[f"s{i}" for i in range(len(part_counts))],
        categories=["Chair"] * len(part_counts),
    )


@pytest.fixture
def make_batch():
    return random_batch
