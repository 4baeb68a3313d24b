"""Deepening a trained model: more transformer layers that start as identities.

A pre-norm encoder layer computes ``x + attn(norm1(x))`` and then ``x + ffn(norm2(x))``. With the
attention's output projection (``attn.out``) and the feed-forward block's last linear layer set
to zero, both branches add exactly 0, so the layer returns its input unchanged. Appending such
layers after the trained ones of a :class:`~spaformer.models.transformer.TransformerEncoder`
(before its final LayerNorm) gives a deeper model that computes exactly what the trained one did
on every input; training then starts from the trained model's predictions rather than from
scratch. (Post-norm layers normalise after the residual sum, so no weights make them identities;
they are refused.) The new layers' other weights keep the deeper model's fresh initialisation,
so the zeroed projections get gradients from the first update on.

Used by ``train.grow_layers`` (docs/training.md): ``train.init_from`` may then name a checkpoint
with fewer layers than the run's model config and otherwise the same config.
"""

from __future__ import annotations

import re

import torch
from torch import Tensor, nn

from spaformer.models.transformer import EncoderLayer, TransformerEncoder

# The parameters of an encoder layer whose zeroing makes it an identity (pre-norm).
IDENTITY_ZEROED = ("attn.out.weight", "attn.out.bias", "ffn.3.weight", "ffn.3.bias")


def numbered_count(state: dict[str, Tensor], prefix: str) -> int:
    """Number of numbered modules ``<prefix><i>.`` (a ModuleList's) that the weights ``state``
    hold: the highest ``i`` + 1, 0 for none."""
    pattern = re.compile(re.escape(prefix) + r"(\d+)\.")
    found = {int(m.group(1)) for key in state if (m := pattern.match(key))}
    return max(found) + 1 if found else 0


def encoder_layer_count(state: dict[str, Tensor], prefix: str) -> int:
    """Number of encoder layers ``prefix.layers.<i>.`` that the weights ``state`` hold."""
    return numbered_count(state, f"{prefix}.layers.")


def check_trained_fits(trained: dict[str, Tensor], own: dict[str, Tensor]) -> None:
    """Check that a model whose state is ``own`` has every tensor of the ``trained`` weights, each
    of the same shape (it may have more: what a grow option adds). Raises ValueError naming the
    first tensors it lacks or the first of another shape."""
    extra = sorted(set(trained) - set(own))
    if extra:
        raise ValueError(f"the trained weights have tensors this model lacks: {', '.join(extra[:3])}")
    for key, value in trained.items():
        if tuple(value.shape) != tuple(own[key].shape):
            raise ValueError(f"{key}: shape {tuple(value.shape)} in the trained weights, "
                             f"{tuple(own[key].shape)} in this model")


def deepened_state(trained: dict[str, Tensor],
                   model: nn.Module) -> tuple[dict[str, Tensor], dict[str, tuple[int, int]]]:
    """A state dict for ``model``: the ``trained`` weights, and for every encoder layer that they
    lack, ``model``'s own initial weights of it with :data:`IDENTITY_ZEROED` set to zero.

    ``model`` must have every tensor of ``trained`` with the same shape, and may have more layers
    in its :class:`TransformerEncoder` modules (appended after the trained ones). Returns the state
    and, per encoder (its module path), ``(trained layers, model layers)``.
    Raises ValueError naming the first tensor that does not fit, or a post-norm encoder that
    would have to grow.
    """
    own = model.state_dict()
    check_trained_fits(trained, own)
    grown: dict[str, tuple[int, int]] = {}
    allowed_missing: set[str] = set()
    state = dict(own)
    for path, module in model.named_modules():
        if not isinstance(module, TransformerEncoder):
            continue
        have, want = encoder_layer_count(trained, path), len(module.layers)
        if have == want:
            continue
        if not all(isinstance(layer, EncoderLayer) and layer.norm_first for layer in module.layers):
            raise ValueError(f"{path}: only pre-norm encoders can grow (model.norm_first: true)")
        grown[path] = (have, want)
        for i in range(have, want):
            layer_prefix = f"{path}.layers.{i}."
            allowed_missing |= {k for k in own if k.startswith(layer_prefix)}
            for name in IDENTITY_ZEROED:
                state[layer_prefix + name] = torch.zeros_like(own[layer_prefix + name])
    missing = sorted(set(own) - set(trained) - allowed_missing)
    if missing:
        raise ValueError(f"the trained weights lack tensors that no new encoder layer explains: "
                         f"{', '.join(missing[:3])}")
    state.update(trained)
    return state, grown


__all__ = ["IDENTITY_ZEROED", "check_trained_fits", "deepened_state", "encoder_layer_count", "numbered_count"]
