"""B-LSTM: a bidirectional LSTM over the parts in assembly order, PQ-NET style seq2seq, then a pose MLP.

The "B-LSTM" baseline of Huang et al., "Generative 3D Part Assembly via Dynamic Graph Learning",
NeurIPS 2020, after the part sequence model of Wu, Zhuang, Xu, Zhang, Chen, "PQ-NET: A Generative
Part Seq2Seq Network for 3D Shapes", CVPR 2020; the "LSTM" row of the SPAFormer paper's tables.

Read top to bottom: PointNet part features ``f_k`` in assembly order -> a bidirectional LSTM
encoder (outputs ``e_k``, 2H wide; its last forward and backward states are the shape code) -> an
LSTM decoder over ``e_k`` that starts from the shape code (forward and backward states side by
side, 2H wide) -> the shared pose head on ``[d_k ⊕ inst_k]`` (``inst_k``: the within-group instance
one-hot, as the original's pose regressor takes it).

What differs from the original:
- PQ-NET's decoder also reconstructs part geometry and stops by itself; here it only carries the
  sequence to the pose head, one step per given part (the number of parts is known);
- no random noise input and no best-of-N (one deterministic prediction, like every model here);
- no semantic part-label input; padding is packed away instead of run through the LSTM.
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
    run_rnn,
)
from spaformer.models.pointnet import PointNetEncoder
from spaformer.models.pose_head import PoseHead
from spaformer.models.registry import register_model


@dataclass(frozen=True)
class LSTMConfig(BaselineConfig):
    """B-LSTM sizes. hidden_dim: LSTM width per direction (the decoder is 2x as wide); num_layers:
    stacked LSTM layers of the encoder and of the decoder; head_dim: width of the pose MLP."""

    hidden_dim: int = 256
    num_layers: int = 1
    head_dim: int = 256

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "hidden_dim", "num_layers", "head_dim")


@register_model("lstm", LSTMConfig)
class LSTMModel(nn.Module):
    """(AssemblyBatch) -> (T, 7) poses ``[t, q]`` of the packed slots; see the module docstring."""

    def __init__(self, cfg: LSTMConfig):
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden_dim
        self.part_encoder = PointNetEncoder(cfg.pointnet_widths, cfg.feature_dim)
        self.seq_encoder = nn.LSTM(cfg.feature_dim, h, cfg.num_layers, batch_first=True, bidirectional=True)
        self.seq_decoder = nn.LSTM(2 * h, 2 * h, cfg.num_layers, batch_first=True)
        self.head = PoseHead(2 * h + cfg.instance_dim, cfg.head_dim)

    def forward(self, batch: AssemblyBatch) -> Tensor:
        check_part_count(batch, self.cfg.max_parts)
        offsets = batch.part_offsets
        encoded, (h_n, c_n) = run_rnn(self.seq_encoder, self.part_encoder(batch.input_points), offsets)
        decoded, _ = run_rnn(self.seq_decoder, encoded, offsets, (both_directions(h_n), both_directions(c_n)))
        if self.cfg.instance_encoding:
            decoded = torch.cat([decoded, instance_encoding(batch, self.cfg.max_parts)], dim=-1)
        return self.head(decoded)

    @torch.no_grad()
    def predict(self, batch: AssemblyBatch) -> Tensor:
        return self.forward(batch)


def both_directions(state: Tensor) -> Tensor:
    """A bidirectional RNN's final state (layers * 2, B, H) -> (layers, B, 2H): per layer, the
    forward and backward states side by side (the decoder's initial state)."""
    n, b, h = state.shape
    return state.view(n // 2, 2, b, h).permute(0, 2, 1, 3).reshape(n // 2, b, 2 * h)
