"""The self-consistency score of a predicted assembly, on boxes placed by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spaformer.scoring.consistency import assembly_consistency


def cube(k: int = 5) -> torch.Tensor:
    g = np.linspace(-0.5, 0.5, k)
    return torch.tensor(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3))


def poses(*translations) -> torch.Tensor:
    t = torch.tensor(translations, dtype=torch.float64)
    return torch.cat([t, torch.tensor([[1.0, 0, 0, 0]]).expand(len(t), 4)], dim=1)


def test_touching_floating_and_overlapping_cubes():
    pts = torch.stack([cube(), cube()])
    # side by side, faces touching: full coverage, no overlap
    c = assembly_consistency(pts, poses([0, 0, 0], [1, 0, 0]))
    assert (c.coverage, c.interpenetration, c.score) == (1.0, 0.0, 1.0)
    # 3 apart: both float
    assert assembly_consistency(pts, poses([0, 0, 0], [3, 0, 0])).coverage == 0.0
    # the same place: every point of each lies in the other's box shrunk to 0.8 (|x| < 0.4): the
    # 5-point grid has coordinates -0.5, -0.25, 0, 0.25, 0.5 -> 3 of 5 per axis inside -> 27/125
    c = assembly_consistency(pts, poses([0, 0, 0], [0, 0, 0]))
    assert c.coverage == 1.0 and c.interpenetration == pytest.approx(27 / 125)
    # a rotation of the second cube about z by 90 degrees changes nothing for a cube
    q = torch.tensor([[1.0, 0, 0, 0], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]], dtype=torch.float64)
    p = torch.cat([torch.zeros(2, 3, dtype=torch.float64), q], dim=1)
    assert assembly_consistency(pts, p).interpenetration == pytest.approx(27 / 125)
