"""PointNet part encoder (Qi et al., CVPR 2017), run on packed valid parts only.

A shared per-point MLP (Linear + BatchNorm + ReLU on a ``(parts * points, C)`` layout, 1.3x faster
on CPU than the equivalent Conv1d), a max-pool over each part's points, and a linear map to the
feature size. Batch-norm statistics come from real parts only, since no padded part is ever fed.

Memory: the widest per-point layer (1024 channels in the paper's widths, ~76 % of the activations)
dominates a training step's memory, since autograd keeps its linear output and its batch-norm
output for every point. With ``fused_pool`` on (``train.fused_pointnet_pool``), the last
Linear + BatchNorm + ReLU + max-pool is computed chunk by chunk by :func:`linear_bn_relu_max`,
which keeps only per-part maxima and per-channel statistics and recomputes each chunk's linear
output in the backward pass: the same numbers (to float rounding) without the
``(parts * points, 1024)`` activations.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.utils.checkpoint import checkpoint

CHUNK_POINTS = 32768  # points per chunk of the fused last layer: a (32768, 1024) float32 chunk is 128 MB


class PointNetEncoder(nn.Module):
    """(T, N, 3) part points in their canonical frames -> (T, feature_dim) part features.

    fused_pool: compute the last per-point layer and the max-pool with :func:`linear_bn_relu_max`
    (less memory, same results); an execution setting, not part of the weights.
    """

    def __init__(self, widths: Sequence[int] = (64, 128, 256), feature_dim: int = 256, fused_pool: bool = False):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for c in widths:
            layers += [nn.Linear(c_in, c), nn.BatchNorm1d(c), nn.ReLU(inplace=True)]
            c_in = c
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(c_in, feature_dim), nn.ReLU(inplace=True),
                                  nn.Linear(feature_dim, feature_dim))
        self.feature_dim = feature_dim
        self.fused_pool = fused_pool
        self._fused_layer = linear_bn_relu_max  # the fused path's last layer + pool (see prepare_compile)

    def forward(self, points: Tensor) -> Tensor:
        t, n, _ = points.shape
        if not self.fused_pool or t * n == 0:
            per_point = self.point_mlp(points.reshape(t * n, 3)).view(t, n, -1)
            return self.head(per_point.max(dim=1).values)
        hidden = self.point_mlp[:-3](points.reshape(t * n, 3)).view(t, n, -1)
        linear, bn = self.point_mlp[-3], self.point_mlp[-2]
        return self.head(self._fused_layer(hidden, linear, bn))

    def prepare_compile(self) -> None:
        """Keep the fused last layer out of ``torch.compile`` (traced, its activation checkpointing
        made a paper-size step 10x slower): called by :mod:`spaformer.engine.speed` before it
        compiles this encoder. Not done at import: ``torch.compiler.disable`` loads the compiler,
        seconds that a process which never compiles should not pay."""
        self._fused_layer = torch.compiler.disable(linear_bn_relu_max, recursive=True)


def _as_float32(t: Tensor) -> Tensor:
    """Half-precision values (from autocast) as float32; others unchanged."""
    return t.float() if t.dtype in (torch.bfloat16, torch.float16) else t


def _chunk_max(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """Per-part max over the points of one chunk's linear output: (K, N, C_in) -> (K, C)."""
    return _as_float32(nn.functional.linear(x, weight, bias).max(dim=1).values)


def _chunk_scatter(x: Tensor, mean: Tensor) -> Tensor:
    """Sum over one chunk's points of the centred outer products: (K, N, C_in) -> (C_in, C_in)."""
    xc = _as_float32(x).reshape(-1, x.shape[-1]) - mean
    return xc.T @ xc


def _chunked(fn, x: Tensor, per_chunk: int, *args) -> list[Tensor]:
    """``fn(chunk, *args)`` for chunks of ``per_chunk`` parts of x; recomputed in the backward pass
    (activation checkpointing) when gradients are recorded, so that only the results are kept."""
    out = []
    for start in range(0, x.shape[0], per_chunk):
        chunk = x[start:start + per_chunk]
        if torch.is_grad_enabled():
            out.append(checkpoint(fn, chunk, *args, use_reentrant=False))
        else:
            out.append(fn(chunk, *args))
    return out


def linear_bn_relu_max(x: Tensor, linear: nn.Linear, bn: nn.BatchNorm1d, chunk_points: int | None = None) -> Tensor:
    """``relu(bn(linear(x))).max(dim=1).values`` without the (T * N, C) activations.

    x: (T, N, C_in) per-point features of T parts; -> (T, C) pooled features; ``bn`` is used as
    ``nn.BatchNorm1d`` would be in its current mode (batch statistics over all T * N points in
    training, updating its running statistics; the running ones in eval); chunk_points: points per
    chunk (whole parts; None: :data:`CHUNK_POINTS`).

    The batch statistics of z = x W^T + b come from x's: mean(z) = mean(x) W^T + b and
    var(z)_c = w_c^T cov(x) w_c (cov(x): C_in x C_in, biased, centred), so z itself is never
    reduced. Batch norm and ReLU are increasing in z where bn's scale s_c is >= 0 and decreasing
    where it is < 0, so the pooled value of a channel is the normalised per-part max of
    sign(s_c) z_c: one matmul with sign-flipped weights and one max per chunk; the chunks are
    recomputed in the backward pass, so the memory is one chunk's, not the whole batch's. Differs
    from the plain path only by float rounding (and, where s_c is exactly 0, by which of several
    tied points a gradient goes to).
    """
    t, n, c_in = x.shape
    per_chunk = max(1, (chunk_points or CHUNK_POINTS) // max(n, 1))
    weight = linear.weight
    bias = linear.bias
    if bn.training or bn.running_mean is None:
        m = t * n
        mean_x = _as_float32(x).reshape(m, c_in).mean(0)
        cov = sum(_chunked(_chunk_scatter, x, per_chunk, mean_x)) / m
        w = _as_float32(weight)
        mean = mean_x @ w.T + (_as_float32(bias) if bias is not None else 0.0)
        var = ((w @ cov) * w).sum(1).clamp_min(0.0)
        if bn.training and bn.track_running_stats:
            _update_running_stats(bn, mean.detach(), var.detach(), m)
    else:
        mean, var = bn.running_mean.float(), bn.running_var.float()
    scale = torch.rsqrt(var + bn.eps)
    if bn.affine:
        scale = scale * bn.weight
    sign = torch.where(scale.detach() >= 0, 1.0, -1.0).to(weight.dtype)  # (C,)
    zmax = torch.cat(_chunked(_chunk_max, x, per_chunk, weight * sign[:, None],
                              bias * sign if bias is not None else None))
    y = (zmax * sign.to(zmax.dtype) - mean) * scale  # zmax * sign: per part, the z whose output is largest
    return torch.relu(y + bn.bias if bn.affine else y)


@torch.no_grad()
def _update_running_stats(bn: nn.BatchNorm1d, mean: Tensor, var: Tensor, count: int) -> None:
    """What ``nn.BatchNorm1d`` does in training: running stats move by ``momentum`` (or the
    cumulative average when it is None) towards the batch mean and the unbiased batch variance."""
    bn.num_batches_tracked += 1
    momentum = bn.momentum if bn.momentum is not None else 1.0 / float(bn.num_batches_tracked)
    unbiased = var * (count / max(count - 1, 1))
    bn.running_mean.lerp_(mean.to(bn.running_mean.dtype), momentum)
    bn.running_var.lerp_(unbiased.to(bn.running_var.dtype), momentum)
