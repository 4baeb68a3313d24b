"""DGL: dynamic graph learning, an iterative graph network that refines every part's pose.

Huang, Zhan, Fan, Mo, Shao, Chen, Guibas, Dong, "Generative 3D Part Assembly via Dynamic Graph
Learning", NeurIPS 2020. Each shape is a complete graph over its parts (self-loops included),
node features start as the PointNet part features ``h_i = f_i`` (256-d), and poses start at the
identity. Iteration ``k = 0 .. K-1`` (K = 5 in the paper):

1. **relation reasoning**: the edge weights ``w_ij``: 1 at ``k = 0``; later
   ``sigmoid(R_{k mod 2}([e(p_i) ⊕ e(p_j)]))`` from a shared pose encoder ``e`` of the poses
   ``p`` of the previous iteration (two relation networks, one for even and one for odd steps);
2. **dynamic part aggregation** (odd k): the node features and pose features of every geometric
   group of 2+ parts are max-pooled, so the group acts as one node (its graph is the sparse one
   of the paper's figure 2); the pooled node features pass no gradient, as in the published code;
3. **message passing**: ``m_i = sum_j w_ij M_k([h_i ⊕ h_j]) / sum_j w_ij`` (pooled features at odd k);
4. **node update**: ``h_i <- U_k([m_i ⊕ h_i])``;
5. **pose**: ``p_i <- G_k([h_i ⊕ inst_i ⊕ p_i])``, the shared pose head (identity at start) on the
   node feature, the instance one-hot of part i within its group, and its previous pose.

``M_k``, ``U_k``, ``G_k`` are separate per iteration. The output is the last iteration's poses;
:meth:`DGLModel.iterate` returns all of them.

What differs from the original:
- **deterministic**: no random noise input and no best-of-N (DGL is generative and reports the
  best of 10 samples per metric, which inflates its numbers); the instance encoding that tells
  identical parts apart is the within-group one-hot (the original's ``instance_label``, which it
  also feeds, next to the noise);
- the loss supervises the last iteration only (the original sums the loss of all K iterations;
  our trainer's interface is one (T, 7) prediction per model);
- no semantic part-label input; the graph is built on packed parts only (no padded nodes); the
  pose head is the shared :class:`PoseHead` (no tanh on the translation).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from spaformer.data.batch import AssemblyBatch
from spaformer.models.baselines.common import (
    BaselineConfig,
    check_part_count,
    group_max,
    instance_encoding,
    mlp,
    require_positive,
    shape_pairs,
)
from spaformer.models.pointnet import PointNetEncoder
from spaformer.models.pose_head import PoseHead
from spaformer.models.registry import register_model

_EPS = 1e-6


@dataclass(frozen=True)
class DGLConfig(BaselineConfig):
    """DGL sizes. feature_dim is also the node, message and pose-feature width (256 in the paper);
    num_iterations: graph iterations K (5 in the paper); pool_groups: the dynamic part aggregation
    at odd iterations; stop_pooled_gradient: the pooled features pass no gradient (as published)."""

    num_iterations: int = 5
    pool_groups: bool = True
    stop_pooled_gradient: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "num_iterations")


@register_model("dgl", DGLConfig)
class DGLModel(nn.Module):
    """(AssemblyBatch) -> (T, 7) poses ``[t, q]`` of the packed slots; see the module docstring.

    Subclasses change the node update through :meth:`node_input_dim` and :meth:`update_nodes`.
    """

    def __init__(self, cfg: DGLConfig):
        super().__init__()
        self.cfg = cfg
        f, k = cfg.feature_dim, cfg.num_iterations
        self.part_encoder = PointNetEncoder(cfg.pointnet_widths, f)
        self.pose_encoder = mlp(7, f, f)
        # relation networks of even / odd iterations: [e(p_i) ⊕ e(p_j)] -> edge logit
        self.relation = nn.ModuleList([nn.Sequential(mlp(2 * f, f), nn.Linear(f, 1)) for _ in range(2)])
        self.message_mlps = nn.ModuleList([mlp(2 * f, f, f) for _ in range(k)])
        self.node_mlps = nn.ModuleList([mlp(self.node_input_dim(), f, f) for _ in range(k)])
        self.heads = nn.ModuleList([PoseHead(f + cfg.instance_dim + 7, f) for _ in range(k)])

    def node_input_dim(self) -> int:
        """Width of the node update's input: ``[m_i ⊕ h_i]``."""
        return 2 * self.cfg.feature_dim

    def update_nodes(self, k: int, h: Tensor, messages: Tensor, batch: AssemblyBatch) -> Tensor:
        """Iteration k's node update: features (T, F) and aggregated messages (T, F) -> (T, F)."""
        return self.node_mlps[k](torch.cat([messages, h], dim=-1))

    def iterate(self, batch: AssemblyBatch) -> list[Tensor]:
        """The poses (T, 7) after every iteration, first to last."""
        cfg = self.cfg
        check_part_count(batch, cfg.max_parts)
        h = self.part_encoder(batch.input_points)
        t = batch.num_parts
        inst = instance_encoding(batch, cfg.max_parts) if cfg.instance_encoding else h.new_zeros(t, 0)
        pose = torch.cat([h.new_zeros(t, 3), h.new_tensor([1.0, 0.0, 0.0, 0.0]).expand(t, 4)], dim=-1)
        receiver, sender = shape_pairs(batch.part_offsets)
        out = []
        for k in range(cfg.num_iterations):
            h_graph = h
            if k == 0:
                weight = h.new_ones(len(receiver))
            else:
                pose_feat = self.pose_encoder(pose)
                if cfg.pool_groups and k % 2 == 1:
                    pose_feat = group_max(pose_feat, batch)
                    h_graph = group_max(h, batch)
                    if cfg.stop_pooled_gradient:
                        h_graph = h_graph.detach()
                pair = torch.cat([pose_feat[receiver], pose_feat[sender]], dim=-1)
                weight = torch.sigmoid(self.relation[k % 2](pair)).squeeze(-1)
            message = self.message_mlps[k](torch.cat([h_graph[receiver], h_graph[sender]], dim=-1))
            total = h.new_zeros(t, message.shape[1]).index_add(0, receiver, weight[:, None] * message)
            norm = h.new_zeros(t).index_add(0, receiver, weight)
            h = self.update_nodes(k, h, total / (norm[:, None] + _EPS), batch)
            pose = self.heads[k](torch.cat([h, inst, pose], dim=-1))
            out.append(pose)
        return out

    def forward(self, batch: AssemblyBatch) -> Tensor:
        return self.iterate(batch)[-1]

    @torch.no_grad()
    def predict(self, batch: AssemblyBatch) -> Tensor:
        return self.forward(batch)
