"""How a training step runs (not what it computes): bf16 autocast and the low-memory PointNet pool.

One home for these choices, used by :class:`spaformer.engine.trainer.Trainer` and by
``benchmarks/bench_train_step.py``'s ``default`` variant, so that the benchmark times exactly what
``spaformer train`` does.

- ``train.bf16``: ``auto`` (the default) turns bfloat16 autocast on where the hardware computes in
  bf16 natively: on a CPU with AMX tiles or AVX-512 BF16 instructions (Sapphire Rapids and later,
  Zen 4 and later), on a CUDA GPU that supports bf16 (Ampere and later). Elsewhere, e.g. a CPU with
  AVX-512 but without those (Ice Lake, Cascade Lake), it stays float32: there bf16 is emulated and
  slower (docs/performance.md has the measurement). ``true`` / ``false`` force it. The loss is
  always computed in float32.
- ``train.fused_pointnet_pool``: every PointNet encoder of the model computes its last per-point
  layer and max-pool chunk by chunk (:func:`spaformer.models.pointnet.linear_bn_relu_max`): the same
  results in a fraction of the memory (batch 128 at the paper's size).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from spaformer.models.pointnet import PointNetEncoder

CPU_BF16_FLAGS = ("amx_bf16", "avx512_bf16")  # /proc/cpuinfo names of native bf16 arithmetic


def cpu_bf16_flags(cpuinfo: str | None = None) -> list[str]:
    """The native-bf16 instruction sets this CPU has (a subset of :data:`CPU_BF16_FLAGS`).

    cpuinfo: the text of ``/proc/cpuinfo`` (read when None); where it cannot be read (not Linux),
    torch's own CPU checks are asked instead.
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = None
    if cpuinfo is not None:
        flags: set[str] = set()
        for line in cpuinfo.splitlines():
            if line.startswith("flags"):
                flags.update(line.partition(":")[2].split())
        return [f for f in CPU_BF16_FLAGS if f in flags]
    found = []
    if getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)():
        found.append("amx_bf16")
    if getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)():
        found.append("avx512_bf16")
    return found


def resolve_bf16(setting: bool | str, device: torch.device, cpuinfo: str | None = None) -> tuple[bool, str]:
    """Whether to train under bf16 autocast on ``device``, and why (one line for the log).

    setting: ``train.bf16`` (True, False or "auto"); cpuinfo: as for :func:`cpu_bf16_flags`.
    """
    if setting is True or setting is False:
        return setting, f"train.bf16={str(setting).lower()}"
    if setting != "auto":
        raise ValueError(f"train.bf16 must be auto, true or false, got {setting!r}")
    if device.type == "cuda":
        ok = torch.cuda.is_bf16_supported()
        return ok, f"auto: this GPU {'supports' if ok else 'does not support'} bf16"
    if device.type == "cpu":
        flags = cpu_bf16_flags(cpuinfo)
        if flags:
            return True, f"auto: this CPU has {', '.join(flags)}"
        return False, "auto: this CPU has neither AMX nor AVX-512 BF16 (bf16 would be emulated)"
    return False, f"auto: no bf16 rule for device type {device.type!r}"


@dataclass(frozen=True)
class StepSettings:
    """The resolved execution settings of a training step."""

    bf16: bool
    bf16_reason: str
    fused_pointnet_pool: bool

    def autocast(self, device: torch.device) -> contextlib.AbstractContextManager:
        """The context the model's forward runs in (bf16 autocast, or nothing)."""
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(device.type, dtype=torch.bfloat16)

    def describe(self) -> str:
        return (f"bf16 autocast {'on' if self.bf16 else 'off'} ({self.bf16_reason}); "
                f"fused PointNet pool {'on' if self.fused_pointnet_pool else 'off'}")


def configure_step(model: nn.Module, train_cfg, device: torch.device, cpuinfo: str | None = None) -> StepSettings:
    """Resolve ``train_cfg``'s (a :class:`~spaformer.engine.config.TrainConfig`) step settings for
    ``device`` and apply those that live in the model (the fused pool of every PointNet encoder)."""
    bf16, reason = resolve_bf16(train_cfg.bf16, device, cpuinfo)
    fused = bool(train_cfg.fused_pointnet_pool)
    for module in model.modules():
        if isinstance(module, PointNetEncoder):
            module.fused_pool = fused
    return StepSettings(bf16, reason, fused)
