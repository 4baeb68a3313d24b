"""SPAFormer (Xu, Zheng, Jin, 3DV 2025): a transformer conditioned on the assembly order.

Read top to bottom: part features from a shared PointNet (packed valid parts only) ->
knowledge enhancement (OEnc, SEnc one-hots concatenated, then a linear map to d_model; REnc as a
rotary embedding inside every attention layer) -> one of two generators -> a shared pose head.

- **parallel**: an L-layer transformer encoder over the part tokens, poses of all parts at once;
  optionally followed by ``feedback_passes`` passes that see the poses of the pass before and
  place every part again (:mod:`spaformer.models.pose_feedback`), or ending in ``hypotheses``
  pose heads of which the most confident answers (:mod:`spaformer.models.pose_hypotheses`).
- **autoregressive** (the paper's eq. 4): the sequence is ``[prompt | steps]``. The prompt holds all
  part tokens (bidirectional among themselves: the global context of the object). Step k's input is
  ``phi1(z_{k-1}) ⊕ phi2(v_k)`` (d/2 each), where ``z_{k-1}`` embeds the pose of the previous step
  (a learned start vector for k = 0) and ``v_k`` is part k's token; step k attends to the prompt and
  to steps <= k only (causal), and its output is part k's pose. Training feeds the GT poses
  (teacher forcing); :meth:`SPAFormer.predict` decodes step by step from its own predictions.

Inputs and outputs are packed (see :class:`spaformer.data.batch.AssemblyBatch`): slot order is the
assembly order, the result is (T, 7) poses ``[t, q]`` in the normalised assembled frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor, nn

from spaformer.data.batch import AssemblyBatch, pad_packed
from spaformer.models.encodings import one_hot_encoding
from spaformer.models.pointnet import PointNetEncoder
from spaformer.models.pose_feedback import (
    FeedbackPass,
    part_half_extents,
    random_shrink_factors,
    shrink_toward_centroid,
)
from spaformer.models.pose_head import PoseHead
from spaformer.models.pose_hypotheses import PoseHypotheses, chosen_poses
from spaformer.models.registry import register_model
from spaformer.models.transformer import TransformerConfig, TransformerEncoder, padding_mask

GENERATORS = ("parallel", "autoregressive")


@dataclass(frozen=True)
class SPAFormerConfig:
    """Sizes and switches of SPAFormer. The paper: d_model 512, 6 layers; the published code 256.
    feedback_passes: pose feedback passes after the parallel generator (0: none, the paper's model).
    feedback_shrink: in training only, half of the shapes have the translations fed to each
    feedback pass drawn together by up to this fraction (0: never; see
    :mod:`spaformer.models.pose_feedback`); it changes no weight, so trained weights may be
    trained on with another value (``training_only``).
    hypotheses: pose heads of the parallel generator (1: one, the paper's model); with K > 1 the
    model outputs the poses of its most confident head and, in training, all K with their
    confidence logits, (T, K, 8) (:mod:`spaformer.models.pose_hypotheses`)."""

    max_parts: int = 20
    pointnet_widths: tuple[int, ...] = (64, 128, 256)
    feature_dim: int = 256
    d_model: int = 256
    num_layers: int = 6
    num_heads: int = 8
    ffn_dim: int = 1024
    dropout: float = 0.1
    norm_first: bool = True
    order_encoding: bool = True
    symmetry_encoding: bool = True
    relation_encoding: bool = True
    generator: str = "parallel"
    feedback_passes: int = 0
    feedback_shrink: float = 0.0
    hypotheses: int = 1
    # entries that change how the model trains but no weight: train.init_from may differ in them
    training_only: ClassVar[tuple[str, ...]] = ("feedback_shrink",)

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS:
            raise ValueError(f"unknown generator {self.generator!r}; choose from {', '.join(GENERATORS)}")
        if self.max_parts < 1 or self.feature_dim < 1:
            raise ValueError("max_parts and feature_dim must be positive")
        if isinstance(self.feedback_passes, bool) or not isinstance(self.feedback_passes, int) \
                or self.feedback_passes < 0:
            raise ValueError(f"feedback_passes must be an integer >= 0, got {self.feedback_passes!r}")
        if self.feedback_passes and self.generator != "parallel":
            raise ValueError("feedback_passes needs the parallel generator (the autoregressive one feeds "
                             "each step the pose before it already)")
        if not 0 <= self.feedback_shrink < 1:
            raise ValueError(f"feedback_shrink must be in [0, 1), got {self.feedback_shrink!r}")
        if self.feedback_shrink and not self.feedback_passes:
            raise ValueError("feedback_shrink needs feedback_passes >= 1 (it perturbs what they are fed)")
        if isinstance(self.hypotheses, bool) or not isinstance(self.hypotheses, int) or self.hypotheses < 1:
            raise ValueError(f"hypotheses must be an integer >= 1, got {self.hypotheses!r}")
        if self.hypotheses > 1 and self.generator != "parallel":
            raise ValueError("hypotheses > 1 needs the parallel generator (the autoregressive one decodes "
                             "one sequence of poses)")
        if self.hypotheses > 1 and self.feedback_passes:
            raise ValueError("hypotheses > 1 and feedback_passes cannot be combined (which hypothesis would "
                             "a pass be fed?)")
        if self.d_model % 2:
            raise ValueError(f"d_model must be even (the autoregressive inputs are d/2 + d/2), got {self.d_model}")
        object.__setattr__(self, "pointnet_widths", tuple(int(w) for w in self.pointnet_widths))

    def transformer(self) -> TransformerConfig:
        return TransformerConfig(d_model=self.d_model, num_layers=self.num_layers, num_heads=self.num_heads,
                                 ffn_dim=self.ffn_dim, dropout=self.dropout, norm_first=self.norm_first,
                                 rotary=self.relation_encoding)


class PartTokenizer(nn.Module):
    """Part features + OEnc + SEnc -> tokens. (T, N, 3) packed points -> (T, d_model)."""

    def __init__(self, cfg: SPAFormerConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = PointNetEncoder(cfg.pointnet_widths, cfg.feature_dim)
        in_dim = cfg.feature_dim + cfg.max_parts * (int(cfg.order_encoding) + int(cfg.symmetry_encoding))
        self.proj = nn.Linear(in_dim, cfg.d_model)

    def forward(self, batch: AssemblyBatch) -> Tensor:
        parts = [self.encoder(batch.input_points)]
        if self.cfg.order_encoding:
            parts.append(one_hot_encoding(batch.position, self.cfg.max_parts, "assembly step"))
        if self.cfg.symmetry_encoding:
            parts.append(one_hot_encoding(batch.input_geo_ids, self.cfg.max_parts, "geometric group"))
        return self.proj(torch.cat(parts, dim=-1))


@register_model("spaformer", SPAFormerConfig)
class SPAFormer(nn.Module):
    """See the module docstring. ``forward(batch)`` -> (T, 7) (teacher forcing for the
    autoregressive generator; in training with ``hypotheses`` K > 1: (T, K, 8), every hypothesis
    and its confidence logit); ``predict(batch)`` -> (T, 7) (sequential decoding)."""

    def __init__(self, cfg: SPAFormerConfig):
        super().__init__()
        self.cfg = cfg
        self.tokenizer = PartTokenizer(cfg)
        self.encoder = TransformerEncoder(cfg.transformer())
        self.head = PoseHead(cfg.d_model)
        self.feedback = nn.ModuleList(FeedbackPass(cfg.transformer()) for _ in range(cfg.feedback_passes))
        if cfg.hypotheses > 1:
            self.hypotheses = PoseHypotheses(cfg.d_model, cfg.hypotheses)
        if cfg.generator == "autoregressive":
            half = cfg.d_model // 2
            self.pose_embed = nn.Sequential(nn.Linear(7, cfg.d_model), nn.ReLU(inplace=True),
                                            nn.Linear(cfg.d_model, cfg.d_model))
            self.start = nn.Parameter(torch.zeros(cfg.d_model))
            self.phi1 = nn.Linear(cfg.d_model, half)  # pose feature z -> d/2
            self.phi2 = nn.Linear(cfg.d_model, half)  # part token v -> d/2
            self.segment = nn.Parameter(torch.zeros(2, cfg.d_model))  # prompt / step type embedding
            nn.init.normal_(self.segment, std=0.02)

    @property
    def matching_in_loss(self) -> bool:
        """Whether the training loss matches identical parts first (True for the parallel generator).

        With teacher forcing, step k is fed the GT poses of steps < k, so the assembly order has
        already said which of several identical parts each slot is: the loss compares slot k with
        its own GT. Matching there would reward a slot for taking another slot's place while the
        next steps are told the GT one was taken, which decoding on its own predictions then
        cannot reproduce (measured: PA 100 teacher-forced but ~80 when decoding, 8 tiny shapes).
        """
        return self.cfg.generator == "parallel"

    def _check_parts(self, batch: AssemblyBatch) -> None:
        most = int(batch.part_counts.max()) if batch.batch_size else 0
        if most > self.cfg.max_parts:
            raise ValueError(f"a shape has {most} parts; this model handles at most {self.cfg.max_parts}")

    def forward(self, batch: AssemblyBatch, all_hypotheses: bool = False) -> Tensor:
        """(T, 7) poses; with ``hypotheses`` K > 1, in training or with ``all_hypotheses``, (T, K, 8):
        every hypothesis's poses and its part confidence logit (the answer is the most confident)."""
        if all_hypotheses and self.cfg.hypotheses < 2:
            raise ValueError("all_hypotheses needs a model with hypotheses > 1")
        self._check_parts(batch)
        tokens, mask = pad_packed(self.tokenizer(batch), batch.part_offsets)
        if self.cfg.generator == "parallel":
            positions = torch.arange(tokens.shape[1], device=tokens.device).expand(tokens.shape[0], -1)
            allowed = padding_mask(mask)
            features = self.encoder(tokens, positions, allowed)
            out = self.head(features)
            if self.cfg.hypotheses > 1:
                every = self.hypotheses(features, out)  # (B, P, K, 8)
                return every[mask] if self.training or all_hypotheses else chosen_poses(every, mask)[mask]
            if len(self.feedback):
                extents, _ = pad_packed(part_half_extents(batch.input_points), batch.part_offsets)
                for feedback_pass in self.feedback:
                    fed = out
                    if self.training and self.cfg.feedback_shrink:
                        factors = random_shrink_factors(out.shape[0], self.cfg.feedback_shrink, out.device)
                        fed = shrink_toward_centroid(out, mask, factors)
                    out = feedback_pass(tokens, fed, extents, positions, allowed)
            return out[mask]
        gt, _ = pad_packed(batch.poses, batch.part_offsets)
        return self._decode_steps(tokens, mask, gt)[mask]

    @torch.no_grad()
    def predict(self, batch: AssemblyBatch) -> Tensor:
        if self.cfg.generator == "parallel":
            return self.forward(batch)
        self._check_parts(batch)
        tokens, mask = pad_packed(self.tokenizer(batch), batch.part_offsets)
        b, p, _ = tokens.shape
        poses = tokens.new_zeros(b, p, 7)
        poses[..., 3] = 1.0
        for k in range(p):
            step_out = self._decode_steps(tokens, mask, poses)
            poses[:, k] = step_out[:, k]
        return poses[mask]

    def _decode_steps(self, tokens: Tensor, mask: Tensor, prev_poses: Tensor) -> Tensor:
        """Autoregressive pass: tokens (B, P, d), mask (B, P), poses (B, P, 7) of the steps
        (step k uses the pose of step k-1 only) -> the poses output at every step (B, P, 7)."""
        b, p, d = tokens.shape
        z = self.pose_embed(prev_poses)  # (B, P, d): z_k is the feature of step k's pose
        z_prev = torch.cat([self.start.expand(b, 1, d), z[:, :-1]], dim=1)
        steps = torch.cat([self.phi1(z_prev), self.phi2(tokens)], dim=-1)
        seq = torch.cat([tokens + self.segment[0], steps + self.segment[1]], dim=1)  # (B, 2P, d)
        idx = torch.arange(p, device=tokens.device)
        positions = torch.cat([idx, idx]).expand(b, -1)
        allowed = autoregressive_mask(mask)
        out = self.encoder(seq, positions, allowed)[:, p:]
        return self.head(out)


def autoregressive_mask(mask: Tensor) -> Tensor:
    """Attention permissions (B, 2P, 2P) of ``[prompt | steps]`` from real-part flags (B, P).

    Prompt queries see the real prompt keys; step k sees the real prompt keys and real steps <= k.
    A padded query also sees itself, so that no row is empty.
    """
    b, p = mask.shape
    causal = torch.tril(torch.ones(p, p, dtype=torch.bool, device=mask.device))
    keys_prompt = mask[:, None, :].expand(b, p, p)
    top = torch.cat([keys_prompt, torch.zeros(b, p, p, dtype=torch.bool, device=mask.device)], dim=2)
    bottom = torch.cat([keys_prompt, causal[None] & mask[:, None, :]], dim=2)
    allowed = torch.cat([top, bottom], dim=1)
    eye = torch.eye(2 * p, dtype=torch.bool, device=mask.device)[None]
    real = torch.cat([mask, mask], dim=1)
    return allowed | (eye & ~real[:, :, None])
