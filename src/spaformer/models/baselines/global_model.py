"""B-Global: each part's feature next to a feature of the whole shape, regressed to a pose by an MLP.

The "B-Global" baseline of Huang, Zhan, Fan, Mo, Shao, Chen, Guibas, Dong, "Generative 3D Part
Assembly via Dynamic Graph Learning", NeurIPS 2020 (section 4), also the "Global" model of
multi_part_assembly. The pose of part i is ``G([f_i ⊕ g ⊕ inst_i])`` with ``f_i`` the part's PointNet
feature, ``g`` a global feature of the shape and ``inst_i`` the within-group instance one-hot.

What differs from the original:
- the global feature is the max over the shape's parts of a second PointNet's part features (the
  original runs a PointNet on the union of all parts' points; multi_part_assembly's copy includes
  the padded parts' points in that union). PointNet's
  max over the union of points is the max over parts of per-part maxes; here the second encoder's
  output MLP runs per part before that max, not after it;
- no random noise input (the original is generative and reports the best of N samples; our
  comparison uses one deterministic prediction for every model);
- no semantic part-label input; the pose head is the shared :class:`PoseHead` (identity at
  initialisation), with no tanh on the translation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from spaformer.data.batch import AssemblyBatch
from spaformer.models.baselines.common import (
    BaselineConfig,
    check_part_count,
    instance_encoding,
    require_positive,
    segment_max,
)
from spaformer.models.pointnet import PointNetEncoder
from spaformer.models.pose_head import PoseHead
from spaformer.models.registry import register_model


@dataclass(frozen=True)
class GlobalConfig(BaselineConfig):
    """B-Global sizes. hidden_dim: width of the pose MLP (the original regressor: 256)."""

    hidden_dim: int = 256

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "hidden_dim")


@register_model("global", GlobalConfig)
class GlobalModel(nn.Module):
    """(AssemblyBatch) -> (T, 7) poses ``[t, q]`` of the packed slots; see the module docstring."""

    def __init__(self, cfg: GlobalConfig):
        super().__init__()
        self.cfg = cfg
        self.part_encoder = PointNetEncoder(cfg.pointnet_widths, cfg.feature_dim)
        self.global_encoder = PointNetEncoder(cfg.pointnet_widths, cfg.feature_dim)
        self.head = PoseHead(2 * cfg.feature_dim + cfg.instance_dim, cfg.hidden_dim)

    def forward(self, batch: AssemblyBatch) -> Tensor:
        check_part_count(batch, self.cfg.max_parts)
        shape = batch.shape_index
        whole = segment_max(self.global_encoder(batch.input_points), shape, batch.batch_size)[shape]
        parts = [self.part_encoder(batch.input_points), whole]
        if self.cfg.instance_encoding:
            parts.append(instance_encoding(batch, self.cfg.max_parts))
        return self.head(torch.cat(parts, dim=-1))

    @torch.no_grad()
    def predict(self, batch: AssemblyBatch) -> Tensor:
        return self.forward(batch)
