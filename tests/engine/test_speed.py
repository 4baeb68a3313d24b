"""The training step's execution settings: when bf16 autocast is chosen, and the fused PointNet pool switch."""

from __future__ import annotations

import pytest
import torch

from spaformer.engine.config import ConfigError, TrainConfig, load_config
from spaformer.engine.speed import configure_step, cpu_bf16_flags, resolve_bf16
from spaformer.models import build_model
from spaformer.models.pointnet import PointNetEncoder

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
    from spaformer.engine.config import ExperimentConfig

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
