"""How plausible a predicted assembly looks on its own (no ground truth): contact minus overlap.

Used by ``--order-search`` to choose among the assemblies of several candidate orders. For one
shape with parts posed by the prediction (normalised units, largest part 1 long):

- **contact coverage**: the share of parts that come within squared distance ``contact`` (default
  0.01, the CA threshold) of some other part: a real object has no floating parts;
- **interpenetration**: per part, the largest share of its points that lie inside another part's
  box shrunk to ``shrink`` of its size (the box of part j: its canonical extents, posed by j's
  predicted pose), averaged over parts: parts do not pass through each other;
- **score** = coverage - interpenetration, in [-1, 1]; higher is more plausible.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from spaformer.geometry.rotation import apply_pose, quat_conjugate, quat_rotate

CONTACT = 0.01
SHRINK = 0.8


@dataclass(frozen=True)
class Consistency:
    coverage: float
    interpenetration: float

    @property
    def score(self) -> float:
        return self.coverage - self.interpenetration


def assembly_consistency(points: Tensor, poses: Tensor, contact: float = CONTACT, shrink: float = SHRINK
                         ) -> Consistency:
    """The :class:`Consistency` of one shape: canonical part points (P, N, 3), poses (P, 7)."""
    p = points.shape[0]
    if p < 2:
        return Consistency(1.0, 0.0)
    pts = points.double()
    pose = poses.double()
    world = apply_pose(pose, pts)  # (P, N, 3)
    flat = world.reshape(-1, 3)
    owner = torch.arange(p).repeat_interleave(pts.shape[1])
    covered = 0
    for i in range(p):
        d = torch.cdist(world[i], flat[owner != i]).min()
        covered += int(d.item() ** 2 < contact)
    half = (pts.amax(dim=1) - pts.amin(dim=1)) / 2 * shrink  # (P, 3) shrunk half extents
    center = (pts.amax(dim=1) + pts.amin(dim=1)) / 2
    # points of every part i in every part j's canonical frame: R_j^T (x - t_j) -> (J, P*N, 3)
    local = quat_rotate(quat_conjugate(pose[:, 3:]), flat[None] - pose[:, None, :3])
    inside = ((local - center[:, None]).abs() < half[:, None]).all(dim=-1)  # (J, P*N)
    inside = inside.view(p, p, -1).double().mean(dim=-1)  # [j, i]: share of i's points inside j
    inside.fill_diagonal_(0.0)
    return Consistency(covered / p, float(inside.max(dim=0).values.mean()))
