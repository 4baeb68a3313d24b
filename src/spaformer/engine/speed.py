"""How a training step runs (not what it computes): bf16 autocast, torch.compile, the low-memory pool.

One home for these choices, used by :class:`spaformer.engine.trainer.Trainer` and by
``benchmarks/bench_train_step.py``'s ``default`` variant, so that the benchmark times exactly what
``spaformer train`` does.

- ``train.bf16``: ``auto`` (the default) turns bfloat16 autocast on where the hardware computes in
  bf16 natively: on a CPU with AMX tiles or AVX-512 BF16 instructions (Sapphire Rapids and later,
  Zen 4 and later), on a CUDA GPU that supports bf16 (Ampere and later). Elsewhere, e.g. a CPU with
  AVX-512 but without those (Ice Lake, Cascade Lake), it stays float32: there bf16 is emulated and
  slower (docs/performance.md has the measurement). ``true`` / ``false`` force it. The loss is
  always computed in float32.
- ``train.compile``: ``auto`` (the default) compiles every PointNet encoder of the model with
  ``torch.compile(dynamic=True)`` (the PointNet is most of a step's arithmetic; the rest of the model
  has data-dependent shapes) when the run is long enough to repay the compilation
  (:data:`COMPILE_MIN_SHAPES` training shapes or more) and, on a CPU, a C++ compiler is there for
  inductor's kernels. On CUDA ``auto`` stays eager: not measured on a GPU yet. ``true`` compiles
  whatever the run's length, ``false`` never. If compiling fails at the first call, the encoder
  says why once and runs eagerly from then on (:class:`CompiledOrEager`): the same numbers.
- The loss's KD-tree searches (matching, chamfers) run on as many threads as torch has
  (:func:`spaformer.geometry.kdtree.search_in_threads`): same neighbours, less waiting.
- On CUDA, Adam runs fused (:func:`adam_options`); TF32 is left as torch sets it (off for
  matmuls, ``torch.backends.cuda.matmul.allow_tf32``), so CUDA float32 results match the CPU's.
- ``train.fused_pointnet_pool``: every PointNet encoder of the model computes its last per-point
  layer and max-pool chunk by chunk (:func:`spaformer.models.pointnet.linear_bn_relu_max`): the same
  results in a fraction of the memory (batch 128 at the paper's size).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from spaformer.models.pointnet import PointNetEncoder

CPU_BF16_FLAGS = ("amx_bf16", "avx512_bf16")  # /proc/cpuinfo names of native bf16 arithmetic
# Training shapes (updates x batch size) from which ``train.compile: auto`` compiles: the saving
# grows with the points a step processes, the cost does not. Measured on a 2-vCPU AMD EPYC (Zen 4),
# docs/performance.md: the first step pays 14 s (quickstart model, batch 32) to 44 s (paper d256,
# batch 16) of compilation, and each later step saves 0.12 s to 0.9 s, so compiling repays itself
# after about 120 x 32 = 3,840 and 50 x 16 = 800 shapes; 16,000 (500 quickstart batches) leaves
# room for the recompilation of validation's eval mode and for slower CPUs.
COMPILE_MIN_SHAPES = 16_000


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


def cpp_compiler() -> str | None:
    """The C++ compiler inductor would use on a CPU (``$CXX``, else c++ / g++ / clang++ on PATH), or None."""
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and (found := shutil.which(name)):
            return found
    return None


def resolve_compile(setting: bool | str, device: torch.device, shapes: int | None,
                    compiler: Callable[[], str | None] = cpp_compiler) -> tuple[bool, str]:
    """Whether to compile the PointNet encoders, and why (one line for the log).

    setting: ``train.compile`` (True, False or "auto"); shapes: the training shapes the run has left
    to process, updates x batch size (None: unknown, which ``auto`` treats as too few); compiler:
    finds the C++ compiler.
    """
    if setting is False:
        return False, "train.compile=false"
    if setting is True:
        if device.type == "cpu" and compiler() is None:
            return False, "train.compile=true, but no C++ compiler (c++, g++, clang++ or $CXX) is on PATH"
        return True, "train.compile=true"
    if setting != "auto":
        raise ValueError(f"train.compile must be auto, true or false, got {setting!r}")
    if device.type != "cpu":
        return False, f"auto: not measured on {device.type} yet (train.compile=true to try)"
    if shapes is None or shapes < COMPILE_MIN_SHAPES:
        left = "an unknown number of" if shapes is None else f"{shapes:,}"
        return False, f"auto: {left} training shapes, compiling pays from {COMPILE_MIN_SHAPES:,}"
    if compiler() is None:
        return False, "auto: no C++ compiler (c++, g++, clang++ or $CXX) on PATH"
    return True, f"auto: {shapes:,} training shapes on a CPU with a C++ compiler"


class CompiledOrEager:
    """A module's forward through ``torch.compile(dynamic=True)``, eager if compiling fails.

    Installed as the module's ``forward`` (an instance attribute, so the weights and their names
    are untouched). The first call that raises while compiling logs the error once through ``log``
    and every call from then on runs the eager forward.
    """

    def __init__(self, module: nn.Module, log: Callable[[str], None] = print):
        self.eager = module.forward
        self.compiled = torch.compile(self.eager, dynamic=True)
        self.name = type(module).__name__
        self.log = log
        self.failed: str | None = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.failed is None:
            try:
                return self.compiled(*args, **kwargs)
            except Exception as error:  # noqa: BLE001 - any compiler failure falls back to eager
                self.failed = f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
                self.log(f"torch.compile of {self.name} failed ({self.failed}); running it eagerly")
        return self.eager(*args, **kwargs)


@dataclass(frozen=True)
class StepSettings:
    """The resolved execution settings of a training step."""

    bf16: bool
    bf16_reason: str
    fused_pointnet_pool: bool
    compile: bool = False
    compile_reason: str = "train.compile=false"
    search_threads: int = 1  # threads of the loss's KD-tree searches (spaformer.geometry.kdtree)

    def autocast(self, device: torch.device) -> contextlib.AbstractContextManager:
        """The context the model's forward runs in (bf16 autocast, or nothing)."""
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(device.type, dtype=torch.bfloat16)

    def describe(self) -> str:
        return (f"bf16 autocast {'on' if self.bf16 else 'off'} ({self.bf16_reason}); "
                f"torch.compile of the PointNet {'on' if self.compile else 'off'} ({self.compile_reason}); "
                f"fused PointNet pool {'on' if self.fused_pointnet_pool else 'off'}; the loss's KD-tree searches "
                f"on {self.search_threads} thread{'' if self.search_threads == 1 else 's'}")


def adam_options(device: torch.device) -> dict[str, bool]:
    """Extra ``torch.optim.Adam`` arguments for ``device``: the fused kernel on CUDA (one kernel for
    all parameters instead of several per tensor; the same update to float rounding), none on a CPU
    (there the update is ~2 % of a step, measured in docs/performance.md)."""
    return {"fused": True} if device.type == "cuda" else {}


def configure_step(model: nn.Module, train_cfg, device: torch.device, cpuinfo: str | None = None,
                   shapes: int | None = None, log: Callable[[str], None] = print) -> StepSettings:
    """Resolve ``train_cfg``'s (a :class:`~spaformer.engine.config.TrainConfig`) step settings for
    ``device`` and apply those that live in the model: the fused pool and the compilation of every
    PointNet encoder. shapes: the training shapes the run has left (for ``train.compile: auto``);
    log: where a compilation failure is reported. The loss's nearest-neighbour searches get as many
    threads as torch has now (they run while torch's threads wait)."""
    bf16, reason = resolve_bf16(train_cfg.bf16, device, cpuinfo)
    compiled, compile_reason = resolve_compile(train_cfg.compile, device, shapes)
    fused = bool(train_cfg.fused_pointnet_pool)
    for module in model.modules():
        if isinstance(module, PointNetEncoder):
            module.fused_pool = fused
            if compiled and not isinstance(module.forward, CompiledOrEager):
                module.prepare_compile()
                module.forward = CompiledOrEager(module, log)
    return StepSettings(bf16, reason, fused, compiled, compile_reason, torch.get_num_threads())
