"""The training step's execution settings: when bf16 autocast and torch.compile are chosen, the fused pool switch."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from spaformer.engine.config import ConfigError, ExperimentConfig, TrainConfig, load_config
from spaformer.engine.speed import (
    COMPILE_MIN_SHAPES,
    CompiledOrEager,
    adam_options,
    configure_step,
    cpu_bf16_flags,
    resolve_bf16,
    resolve_compile,
)
from spaformer.models import build_model
from spaformer.models.pointnet import PointNetEncoder, linear_bn_relu_max

CPU = torch.device("cpu")
ICE_LAKE = "processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512bw avx512_vnni\n"  # this kind of dev machine
SAPPHIRE_RAPIDS = ICE_LAKE.replace("avx512_vnni", "avx512_vnni avx512_bf16 amx_bf16 amx_tile amx_int8")
ZEN4 = ICE_LAKE.replace("avx512_vnni", "avx512_vnni avx512_bf16")


def test_cpu_bf16_flags_reads_the_flag_line():
    assert cpu_bf16_flags(ICE_LAKE) == []
    assert cpu_bf16_flags(SAPPHIRE_RAPIDS) == ["amx_bf16", "avx512_bf16"]
    assert cpu_bf16_flags(ZEN4) == ["avx512_bf16"]
    assert cpu_bf16_flags("model name\t: amx_bf16 in the name only\n") == []  # only the flags line counts


@pytest.mark.parametrize(("cpuinfo", "expected"), [(ICE_LAKE, False), (SAPPHIRE_RAPIDS, True), (ZEN4, True)])
def test_auto_bf16_only_where_the_cpu_computes_bf16_natively(cpuinfo, expected):
    on, reason = resolve_bf16("auto", CPU, cpuinfo)
    assert on is expected and reason.startswith("auto:")


def test_forced_bf16_ignores_the_hardware():
    assert resolve_bf16(True, CPU, ICE_LAKE)[0] is True
    assert resolve_bf16(False, CPU, SAPPHIRE_RAPIDS)[0] is False
    with pytest.raises(ValueError, match="train.bf16"):
        resolve_bf16("yes", CPU, ICE_LAKE)


def test_train_bf16_config_values():
    assert TrainConfig().bf16 == "auto" and TrainConfig().fused_pointnet_pool is False
    assert load_config("quickstart", ["train.bf16=true"]).train.bf16 is True
    assert load_config("quickstart", ["train.bf16=auto"]).train.bf16 == "auto"
    with pytest.raises(ConfigError, match="train.bf16 must be auto, true or false, got 'sometimes'"):
        load_config("quickstart", ["train.bf16=sometimes"])


def test_configure_step_sets_every_pointnet_and_the_autocast():
    model = build_model("global", ExperimentConfig(model={"name": "global"}).model_config())
    encoders = [m for m in model.modules() if isinstance(m, PointNetEncoder)]
    assert len(encoders) == 2  # the part and the whole-shape encoders
    s = configure_step(model, TrainConfig(fused_pointnet_pool=True, bf16=True), CPU)
    assert all(m.fused_pool for m in encoders) and s.bf16
    with s.autocast(CPU):
        assert torch.is_autocast_enabled("cpu")
    s = configure_step(model, TrainConfig(bf16=False), CPU)
    assert not any(m.fused_pool for m in encoders)
    with s.autocast(CPU):
        assert not torch.is_autocast_enabled("cpu")
    assert "bf16 autocast off (train.bf16=false)" in s.describe()


def _compiler() -> str:
    return "/usr/bin/c++"


def _no_compiler() -> None:
    return None


def test_auto_compile_only_for_runs_long_enough_to_repay_it():
    assert COMPILE_MIN_SHAPES == 16_000  # 500 quickstart batches of 32
    assert resolve_compile("auto", CPU, 16_000, _compiler) == (True, "auto: 16,000 training shapes on a CPU "
                                                                      "with a C++ compiler")
    on, reason = resolve_compile("auto", CPU, 4_000, _compiler)  # a quick suite's run: 500 updates at batch 8
    assert on is False and reason == "auto: 4,000 training shapes, compiling pays from 16,000"
    assert resolve_compile("auto", CPU, None, _compiler)[0] is False  # unknown length: too few
    on, reason = resolve_compile("auto", CPU, 10**6, _no_compiler)
    assert on is False and "no C++ compiler" in reason
    on, reason = resolve_compile("auto", torch.device("cuda"), 10**6, _compiler)
    assert on is False and "not measured on cuda" in reason


def test_forced_compile_ignores_the_run_length_but_needs_a_compiler():
    assert resolve_compile(True, CPU, 1, _compiler) == (True, "train.compile=true")
    on, reason = resolve_compile(True, CPU, 1, _no_compiler)
    assert on is False and "no C++ compiler" in reason
    assert resolve_compile(False, CPU, 10**6, _compiler) == (False, "train.compile=false")
    with pytest.raises(ValueError, match="train.compile"):
        resolve_compile("sometimes", CPU, 1, _compiler)
    with pytest.raises(ConfigError, match="train.compile must be auto, true or false, got 'often'"):
        load_config("quickstart", ["train.compile=often"])
    assert load_config("quickstart", ["train.compile=false"]).train.compile is False


def test_configure_step_compiles_every_pointnet_but_keeps_the_weights_names(monkeypatch):
    model = build_model("global", ExperimentConfig(model={"name": "global"}).model_config())
    names = list(model.state_dict())
    monkeypatch.setattr(torch, "compile", lambda fn, **kw: fn)  # what is compiled, not how
    s = configure_step(model, TrainConfig(compile=True), CPU, shapes=1)
    encoders = [m for m in model.modules() if isinstance(m, PointNetEncoder)]
    assert s.compile and all(isinstance(m.forward, CompiledOrEager) for m in encoders)
    assert list(model.state_dict()) == names
    configure_step(model, TrainConfig(compile=True), CPU, shapes=1)  # twice: not wrapped twice
    assert not any(isinstance(m.forward.eager, CompiledOrEager) for m in encoders)
    assert "torch.compile of the PointNet on (train.compile=true)" in s.describe()


def _compiled_encoder(parts: int, points: int) -> tuple[PointNetEncoder, torch.Tensor, torch.Tensor, list[str]]:
    """A small PointNet with its forward behind CompiledOrEager, an input, its eager output, the log."""
    torch.manual_seed(0)
    enc = PointNetEncoder((8, 16), 4)
    x = torch.randn(parts, points, 3)
    eager = enc(x)
    logged: list[str] = []
    enc.forward = CompiledOrEager(enc, logged.append)
    return enc, x, eager, logged


def test_a_failed_compilation_falls_back_to_eager_once(monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("InductorError: no working C++ compiler\nlong traceback")

    monkeypatch.setattr(torch, "compile", lambda fn, **kw: broken)
    enc, x, expected, logged = _compiled_encoder(3, 10)
    torch.testing.assert_close(enc(x), expected)
    torch.testing.assert_close(enc(x), expected)
    assert logged == ["torch.compile of PointNetEncoder failed (RuntimeError: InductorError: no working C++ "
                      "compiler); running it eagerly"]


def test_the_compiled_pointnet_computes_what_the_eager_one_does():
    # The real compiler: a torch upgrade that breaks the compiled path fails here, not in a long run.
    pytest.importorskip("torch._inductor")
    if resolve_compile(True, CPU, 1)[0] is False:
        pytest.skip("no C++ compiler for inductor")
    enc, x, eager, logged = _compiled_encoder(5, 12)
    torch.testing.assert_close(enc(x), eager, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(enc(x[:3]), enc.forward.eager(x[:3]), rtol=1e-5, atol=1e-6)  # another part count
    assert logged == []


def test_adam_is_fused_on_cuda_only():
    assert adam_options(CPU) == {}
    assert adam_options(torch.device("cuda", 0)) == {"fused": True}


def test_importing_the_trainer_does_not_load_the_compiler():
    # torch._dynamo costs seconds to import: a process that never compiles (assemble, evaluate,
    # a short training run) must not pay for it.
    code = ("import sys, spaformer.cli, spaformer.engine.trainer, spaformer.engine.speed, spaformer.models; "
            "print('torch._dynamo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_compiled_encoder_keeps_its_fused_layer_out_of_the_graph():
    enc = PointNetEncoder((8, 16), 4, fused_pool=True)
    assert enc._fused_layer is linear_bn_relu_max
    configure_step(enc, TrainConfig(compile=True, fused_pointnet_pool=True), CPU, shapes=1)
    assert enc._fused_layer is not linear_bn_relu_max and enc.fused_pool  # the compiler-disabled twin
