"""Pose feedback: passes that see the assembly laid out so far and place every part again.

The parallel generator places all parts in one pass from their shapes and steps alone: a part does
not know where the others went, so two shelves may take one height and a panel may stand inside
another. A feedback pass reads, for every part, the pose of the pass before and the box it then
fills in the assembled frame, adds their embedding to the part's token and runs its own encoder
and pose head on the result, so attention can compare where the parts were put (two boxes that
overlap, a part far from all others) and move them. The last pass's poses are the output; the
loss is on them, and gradients flow through every pass.

Per part the feedback features (:func:`feedback_features`, 15 numbers) are the translation ``t``
(3), the rotation matrix ``R`` of ``q`` row by row (9) and the half-extents of the part's
canonical box turned into the assembled frame, ``|R| e`` (3), where ``e`` is half of the extent
(max - min) of the part's model points along each canonical axis: a box of half-extents ``e``
turned by ``R`` has the axis-aligned half-extents ``|R| e`` (absolute values elementwise).

A pass only learns to correct the errors it is shown, and on the training shapes the generator's
are small; on real parts the layouts come out drawn together (docs/results/real-furniture/).
With ``feedback_shrink`` s > 0, in training only, half of the shapes have the translations fed to
each pass pulled towards their mean by a factor drawn from [1 - s, 1]
(:func:`shrink_toward_centroid`), so the pass learns to spread a layout that is too tight, and,
from the other half, to leave one alone.

A pass starts as a copy of the generator it follows, and its embedding's last layer starts at
zero, so a model grown by feedback passes from trained weights (:func:`with_feedback_passes`,
``train.grow_feedback``) first predicts exactly what the trained model did.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from spaformer.geometry.rotation import quat_to_matrix
from spaformer.models.growth import check_trained_fits, numbered_count
from spaformer.models.pose_head import PoseHead
from spaformer.models.transformer import TransformerConfig, TransformerEncoder

FEEDBACK_FEATURES = 15  # t (3) + R row-major (9) + |R| e (3)


def part_half_extents(points: Tensor) -> Tensor:
    """Half of each part's extent along its canonical axes. (T, N, 3) -> (T, 3)."""
    return (points.amax(dim=1) - points.amin(dim=1)) / 2


def feedback_features(poses: Tensor, half_extents: Tensor) -> Tensor:
    """``[t, R (row-major), |R| e]`` of poses ``[t, q]`` (..., 7) and canonical half-extents
    ``e`` (..., 3) -> (..., 15); frames: ``t`` and ``|R| e`` in the assembled frame."""
    rot = quat_to_matrix(poses[..., 3:])
    box = (rot.abs() @ half_extents.unsqueeze(-1)).squeeze(-1)
    return torch.cat([poses[..., :3], rot.flatten(-2), box], dim=-1)


def shrink_toward_centroid(poses: Tensor, valid: Tensor, factors: Tensor) -> Tensor:
    """Each shape's translations moved towards their mean by its factor: ``c + f (t - c)``, with
    ``c`` the mean translation of the shape's valid parts. poses (B, P, 7), valid (B, P) bool,
    factors (B,) -> (B, P, 7); rotations and padded rows unchanged."""
    weight = valid.unsqueeze(-1).to(poses.dtype)
    centre = (poses[..., :3] * weight).sum(1, keepdim=True) / weight.sum(1, keepdim=True).clamp(min=1)
    moved = centre + factors.view(-1, 1, 1).to(poses.dtype) * (poses[..., :3] - centre)
    return torch.cat([torch.where(valid.unsqueeze(-1), moved, poses[..., :3]), poses[..., 3:]], dim=-1)


def random_shrink_factors(shapes: int, max_shrink: float, device: torch.device) -> Tensor:
    """(shapes,) factors for :func:`shrink_toward_centroid`: 1 for half of the shapes (drawn at
    random), uniform in [1 - max_shrink, 1] for the others."""
    drawn = 1 - max_shrink * torch.rand(shapes, device=device)
    return torch.where(torch.rand(shapes, device=device) < 0.5, torch.ones_like(drawn), drawn)


class FeedbackPass(nn.Module):
    """One pass: tokens (B, P, d) + embedded feedback of the previous poses (B, P, 7) and the
    parts' half-extents (B, P, 3) -> an encoder of its own -> a pose head -> poses (B, P, 7)."""

    def __init__(self, cfg: TransformerConfig):
        super().__init__()
        d = cfg.d_model
        self.embed = nn.Sequential(nn.Linear(FEEDBACK_FEATURES, d), nn.ReLU(inplace=True), nn.Linear(d, d))
        nn.init.zeros_(self.embed[2].weight)
        nn.init.zeros_(self.embed[2].bias)
        self.encoder = TransformerEncoder(cfg)
        self.head = PoseHead(d)

    def forward(self, tokens: Tensor, poses: Tensor, half_extents: Tensor, positions: Tensor,
                allowed: Tensor) -> Tensor:
        x = tokens + self.embed(feedback_features(poses, half_extents))
        return self.head(self.encoder(x, positions, allowed))


def feedback_pass_count(state: dict[str, Tensor]) -> int:
    """Number of feedback passes ``feedback.<i>.`` that the weights ``state`` hold."""
    return numbered_count(state, "feedback.")


def with_feedback_passes(trained: dict[str, Tensor], model: nn.Module) -> tuple[dict[str, Tensor], int]:
    """A state dict for ``model`` (a SPAFormer with more feedback passes than ``trained`` holds):
    the trained weights, and every missing pass ``i`` as a copy of the encoder and pose head of
    the pass before it (``encoder``/``head`` for the first), with ``model``'s fresh embedding
    whose last layer is zero. Returns the state and the number of passes the weights had.

    Raises ValueError naming a tensor the model lacks, one of another shape, or a missing tensor
    that no new pass explains.
    """
    own = model.state_dict()
    check_trained_fits(trained, own)
    have, want = feedback_pass_count(trained), feedback_pass_count(own)
    state = dict(trained)
    for i in range(have, want):
        prefix = f"feedback.{i}."
        source = f"feedback.{i - 1}." if i else ""
        for key, value in own.items():
            if not key.startswith(prefix):
                continue
            rest = key[len(prefix):]
            if rest.startswith(("encoder.", "head.")):
                if source + rest not in state:
                    raise ValueError(f"the trained weights lack {source + rest}, which {key} starts as a copy of")
                state[key] = state[source + rest].clone()
            else:  # the embedding: fresh, its last layer zero (FeedbackPass.__init__)
                state[key] = value.clone()
    missing = sorted(set(own) - set(state))
    if missing:
        raise ValueError(f"the trained weights lack tensors that no new feedback pass explains: "
                         f"{', '.join(missing[:3])}")
    return state, have


__all__ = ["FEEDBACK_FEATURES", "FeedbackPass", "feedback_features", "feedback_pass_count",
           "part_half_extents", "random_shrink_factors", "shrink_toward_centroid", "with_feedback_passes"]
