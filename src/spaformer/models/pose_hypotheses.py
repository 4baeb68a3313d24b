"""Pose hypotheses: K pose heads on the generator's part tokens, the most confident one answers.

A set of parts often admits several assemblies: a box of panels stands as a tall cabinet or lies
as a sideboard, a square top may turn a quarter, two identical rails can take either height. A
regressor trained with one answer per input learns the mean of the answers it cannot tell apart:
layouts drawn together and parts tilted between the turns they might take, which is what the real
objects get (docs/results/real-furniture/). With ``hypotheses`` K > 1 the parallel generator ends
in K pose heads that read the same part tokens; the loss
(:func:`spaformer.scoring.losses.hypothesis_loss`, "winner takes all") trains, per shape, the head
whose assembly is nearest the ground truth (the others with a small weight, so that none is left
behind), and a confidence head learns which head wins. At inference the head with the highest
confidence gives the poses: one assembly per shape, never a mean of several.

Shapes of the training output (:meth:`PoseHypotheses.forward`): (B, P, K, 8), per part and
hypothesis the pose ``[t, q]`` (7) and the part's confidence logit (1); a shape's logit for
hypothesis k is the mean over its real parts (:func:`shape_logits`). The confidence head reads the
part tokens detached, so it learns which head wins without pulling the encoder towards it.

Hypothesis 0 is the model's ``head``, so a model with K = 1 has no extra weight. Grown from trained
weights (:func:`with_hypotheses`, ``train.grow_hypotheses``), the new heads are copies of the
trained one with every weight perturbed by a relative :data:`COPY_NOISE` (identical copies would
win together forever), and the confidence head's last layer starts at zero: every hypothesis has
the same confidence, the first is chosen, and the grown model first predicts exactly what the
trained one did.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from spaformer.models.growth import check_trained_fits, numbered_count
from spaformer.models.pose_head import PoseHead

COPY_NOISE = 0.02  # relative standard deviation of the perturbation of a copied head's weights
HEADS = "hypotheses.heads."  # the state-dict prefix of heads 1..K-1 (head 0 is ``head``)


class PoseHypotheses(nn.Module):
    """Heads 1..K-1 and the confidence head of a model whose ``head`` is hypothesis 0."""

    def __init__(self, d_model: int, hypotheses: int):
        super().__init__()
        if hypotheses < 2:
            raise ValueError(f"PoseHypotheses needs 2 or more hypotheses, got {hypotheses}")
        self.heads = nn.ModuleList(PoseHead(d_model) for _ in range(hypotheses - 1))
        self.confidence = nn.Sequential(nn.Linear(d_model, d_model), nn.ReLU(inplace=True),
                                        nn.Linear(d_model, hypotheses))
        nn.init.zeros_(self.confidence[-1].weight)
        nn.init.zeros_(self.confidence[-1].bias)

    @property
    def count(self) -> int:
        return len(self.heads) + 1

    def forward(self, features: Tensor, first: Tensor) -> Tensor:
        """features (B, P, d) part tokens, first (B, P, 7) hypothesis 0's poses -> (B, P, K, 8)."""
        poses = torch.stack([first, *(head(features) for head in self.heads)], dim=2)
        logits = self.confidence(features.detach())[..., None]  # (B, P, K, 1)
        return torch.cat([poses, logits], dim=-1)


def shape_logits(out: Tensor, mask: Tensor) -> Tensor:
    """Per-shape confidence logits (B, K): the mean over each shape's real parts (``mask`` (B, P))
    of the part logits ``out[..., 7]`` of a (B, P, K, 8) hypotheses output."""
    weights = mask.to(out.dtype)[..., None]
    return (out[..., 7] * weights).sum(1) / weights.sum(1).clamp(min=1)


def chosen_poses(out: Tensor, mask: Tensor) -> Tensor:
    """The poses (B, P, 7) of each shape's most confident hypothesis (the first of equals)."""
    best = shape_logits(out, mask).argmax(-1)  # (B,)
    index = best[:, None, None, None].expand(-1, out.shape[1], 1, 7)
    return out[..., :7].gather(2, index).squeeze(2)


def hypothesis_count(state: dict[str, Tensor]) -> int:
    """Number of pose hypotheses the weights ``state`` hold (1: ``head`` alone)."""
    return numbered_count(state, HEADS) + 1


def with_hypotheses(trained: dict[str, Tensor], model: nn.Module, seed: int = 0) -> tuple[dict[str, Tensor], int]:
    """A state dict for ``model`` (a SPAFormer with more pose hypotheses than ``trained`` holds):
    the trained weights; every missing head a copy of ``head`` with each tensor ``w`` perturbed to
    ``w + COPY_NOISE * std(w) * N(0, 1)`` (seeded by ``seed`` and the head's number); the
    confidence head ``model``'s own (its last layer zero). Returns the state and the number of
    hypotheses the weights had.

    Raises ValueError naming a tensor the model lacks, one of another shape, or a missing tensor
    that no new hypothesis explains.
    """
    own = model.state_dict()
    check_trained_fits(trained, own)
    have, want = hypothesis_count(trained), hypothesis_count(own)
    state = dict(trained)
    for i in range(have - 1, want - 1):
        prefix = f"{HEADS}{i}."
        generator = torch.Generator().manual_seed(seed * 1000 + i)
        for key in own:
            if not key.startswith(prefix):
                continue
            source = "head." + key[len(prefix):]
            if source not in state:
                raise ValueError(f"the trained weights lack {source}, which {key} starts as a copy of")
            w = state[source]
            noise = torch.randn(w.shape, generator=generator, dtype=torch.float64).to(w.dtype)
            state[key] = w + COPY_NOISE * (w.float().std() if w.numel() > 1 else w.abs().float()) * noise
    for key, value in own.items():
        if key.startswith("hypotheses.confidence.") and key not in state:
            state[key] = value.clone()
    missing = sorted(set(own) - set(state))
    if missing:
        raise ValueError(f"the trained weights lack tensors that no new hypothesis explains: {', '.join(missing[:3])}")
    return state, have


__all__ = ["COPY_NOISE", "PoseHypotheses", "chosen_poses", "hypothesis_count", "shape_logits", "with_hypotheses"]
