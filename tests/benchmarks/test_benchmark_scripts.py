"""The benchmark scripts in their smallest form: each runs, writes valid JSON whose numbers are consistent
(rates = counts / times, counted FLOPs above a hand-derived floor, the GPU check's verdict). Nothing here
times anything: speed lives in ``benchmarks/``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(autouse=True)
def bench_path(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))


def load(path: Path) -> dict:
    return json.loads(path.read_text())


def test_counts_at_mean_hits_the_mean_with_floor_and_ceil():
    from benchlib import counts_at_mean

    # 7.64 * 25 = 191 parts = 25 * 7 + 16: sixteen shapes of 8 parts, nine of 7.
    assert counts_at_mean(7.64, 25) == [8] * 16 + [7] * 9
    assert counts_at_mean(3.0, 4) == [3, 3, 3, 3]


def test_part_counts_of_the_synthetic_distribution_lie_in_its_range():
    from benchlib import part_counts

    counts = part_counts(None, max_shapes=40)
    assert len(counts) >= 40 and counts.min() >= 2 and counts.max() <= 20


def test_the_general_sizes_differ_by_one_feedback_pass_or_the_pose_hypotheses_only():
    from dataclasses import replace

    from benchlib import make_model, model_config

    plain, grown = model_config("general"), model_config("general-feedback1")
    assert (plain.feedback_passes, grown.feedback_passes) == (0, 1)
    assert replace(grown, feedback_passes=0) == plain
    extra = {n for n, _ in make_model("general-feedback1").named_parameters()} - \
        {n for n, _ in make_model("general").named_parameters()}
    assert extra and all(n.startswith("feedback.0.") for n in extra)
    heads = model_config("general-hypotheses4")
    assert heads.hypotheses == 4 and replace(heads, hypotheses=1) == plain


def test_train_step_quick(tmp_path, tiny_dataset_dir):
    import bench_train_step

    out = tmp_path / "train_step.json"
    assert bench_train_step.main(["--quick", "--data", str(tiny_dataset_dir), "--variants", "padded", "bf16",
                                  "default", "fused", "--out", str(out)]) == 0
    rec = load(out)
    rows = {r["variant"]: r for r in rec["results"]}
    assert set(rows) == {"packed", "padded", "bf16", "default", "fused"}  # packed is added as the reference
    assert rows["packed"]["speedup_vs_packed"] == 1.0 and rows["packed"]["loss_last_rel_diff"] == 0.0
    for r in rows.values():
        assert r["samples_per_s"] == pytest.approx(r["batch"] / r["step_s"])
    assert 0 < rows["bf16"]["grad_norm_rel_diff"] < 0.05  # bf16 changes the numbers, a little
    assert rows["fused"]["fused_pool"] and rows["fused"]["grad_norm_rel_diff"] < 1e-5  # same numbers
    # default: the trainer's own resolution of TrainConfig() on this machine
    from spaformer.engine.config import TrainConfig
    from spaformer.engine.speed import resolve_bf16

    assert rows["default"]["bf16"] == resolve_bf16(TrainConfig().bf16, torch.device("cpu"))[0]
    assert rows["default"]["fused_pool"] == TrainConfig().fused_pointnet_pool
    assert rows["default"]["compile"] is False and rec["run_updates"] == 1  # a smoke run: resolved for 1 update
    assert rec["machine"]["load_average_before"] and rec["process_cpu_s"] > 0 and rec["peak_rss_mb"] > 10


def test_inference_quick(tmp_path, tiny_dataset_dir):
    import bench_inference

    out = tmp_path / "inference.json"
    assert bench_inference.main(["--quick", "--data", str(tiny_dataset_dir), "--out", str(out)]) == 0
    (row,) = load(out)["results"]
    assert row["model"] == "quickstart" and row["points_per_part"] == 32 and row["latency_shapes"] == 3
    (t,) = row["throughput"]
    assert t["batch"] == 4 and t["shapes_per_s"] == pytest.approx(4 / t["median_s"])


def test_ceiling_quick_counts_at_least_the_pointnet_flops(tmp_path, tiny_dataset_dir):
    import bench_ceiling

    out = tmp_path / "ceiling.json"
    assert bench_ceiling.main(["--quick", "--data", str(tiny_dataset_dir), "--out", str(out)]) == 0
    rec = load(out)
    for r in rec["matmul"]:
        m, k, _, n = (int(v) for v in r["shape"].replace(" @ ", "x").split("x"))
        assert r["gflops"] == pytest.approx(2 * m * k * n / r["median_s"] / 1e9)
    (model,) = rec["models"]
    # The quickstart PointNet alone: per point 2 * (3*32 + 32*64 + 64*128) = 20,672 FLOPs forward.
    pointnet = 20672 * 32 * model["mean_parts"]
    assert model["flops_forward_per_sample"] > pointnet
    # Backward of a linear layer costs about twice its forward (weights and inputs).
    ratio = model["flops_forward_backward_per_sample"] / model["flops_forward_per_sample"]
    assert 2.0 < ratio < 3.5
    assert model["fraction_of_ceiling"] == pytest.approx(model["achieved_gflops"] / model["ceiling_gflops"])


def test_matmul_rate_counts_two_flops_per_multiply_add():
    from bench_ceiling import matmul_rate

    r = matmul_rate(8, 4, 2, threads=1, repeats=1)
    assert r["shape"] == "8x4 @ 4x2" and not r["square"]
    assert r["gflops"] * 1e9 * r["median_s"] == pytest.approx(2 * 8 * 4 * 2)


def test_build_quick_with_and_without_the_partnet_samples(tmp_path):
    import bench_build

    out = tmp_path / "build.json"
    assert bench_build.main(["--quick", "--partnet", str(tmp_path / "absent"), "--out", str(out)]) == 0
    rec = load(out)
    (synth,) = rec["results"]
    assert synth["source"] == "synthetic" and synth["shapes"] == 21
    assert synth["shapes_per_s"] == pytest.approx(21 / synth["wall_s"])
    assert rec["notes"] == [f"PartNet import skipped: {tmp_path / 'absent'} is absent"]
    if not bench_build.PARTNET_SAMPLES.is_dir():
        pytest.skip("../shared/data/partnet_samples absent")
    assert bench_build.main(["--quick", "--workers", "1", "--out", str(out)]) == 0
    partnet = load(out)["results"][-1]
    assert (partnet["source"], partnet["shapes"], partnet["parts"]) == ("partnet", 2, 32 + 27)


def test_scaling_quick_writes_every_sweep_and_the_plot(tmp_path):
    import bench_scaling

    out, png = tmp_path / "scaling.json", tmp_path / "scaling.png"
    assert bench_scaling.main(["--quick", "--out", str(out), "--plot", str(png)]) == 0
    rec = load(out)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sweeps = {(r["sweep"], r["parts"], r["points"], r["batch"]) for r in rec["results"]}
    # base (3 parts, 16 points, batch 2) in every sweep, plus parts 2, points 32, batch 1
    assert sweeps == {("parts", 3, 16, 2), ("points", 3, 16, 2), ("batch", 3, 16, 2),
                      ("parts", 2, 16, 2), ("points", 3, 32, 2), ("batch", 3, 16, 1)}
    for r in rec["results"]:
        assert r["us_per_point"] == pytest.approx(1e6 * r["step_s"] / (r["parts"] * r["points"] * r["batch"]))


@pytest.mark.skipif(torch.cuda.is_available(), reason="tests the CPU-only path")
def test_gpu_check_without_cuda_passes_its_cpu_smoke_check(tmp_path, tiny_dataset_dir):
    import gpu_check

    out = tmp_path / "gpu.json"
    assert gpu_check.main(["--data", str(tiny_dataset_dir), "--out", str(out)]) == 0
    rec = load(out)
    assert rec["passed"] and rec["device"].startswith("none")
    assert {c["value"] for c in rec["checks"]} >= {"loss", "train_poses", "eval_poses", "grad_norm"}
    assert all(c["rel_diff"] == 0.0 for c in rec["checks"])  # CPU against CPU: bit-identical


@pytest.mark.skipif(torch.cuda.is_available(), reason="tests the CPU-only path")
def test_gpu_check_exits_nonzero_when_a_value_differs(tmp_path, tiny_dataset_dir, monkeypatch):
    import gpu_check

    real, calls = gpu_check.run_on, []

    def skewed(model, batches, device):
        out = real(model, batches, device)
        calls.append(device)
        if len(calls) % 2 == 0:  # the "device" side of each comparison
            out["loss"] *= 1.01
        return out

    monkeypatch.setattr(gpu_check, "run_on", skewed)
    out = tmp_path / "gpu.json"
    assert gpu_check.main(["--data", str(tiny_dataset_dir), "--out", str(out)]) == 1
    bad = [c for c in load(out)["checks"] if not c["ok"]]
    assert [(c["size"], c["value"]) for c in bad] == [("quickstart", "loss"), ("paper-d256", "loss")]
    assert all(c["rel_diff"] == pytest.approx(0.01) for c in bad)


@pytest.mark.skipif(torch.cuda.is_available(), reason="tests the CPU-only path")
def test_gpu_check_script_says_no_cuda_and_exits_zero(tmp_path, tiny_dataset_dir):
    env = {**os.environ, "PYTHON": sys.executable, "CUDA_VISIBLE_DEVICES": "", "OMP_NUM_THREADS": "1"}
    res = subprocess.run(["bash", str(BENCH / "gpu_check.sh"), "--data", str(tiny_dataset_dir),
                          "--out", str(tmp_path / "gpu.json")], env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "CUDA is not available" in res.stdout and "all values agree" in res.stdout
    assert load(tmp_path / "gpu.json")["passed"]


def test_run_all_selects_scripts_by_name():
    import run_all

    assert [p.name for p in run_all.scripts("chamfer,bench_train_step.py")] == [
        "bench_chamfer.py", "bench_train_step.py"]
    with pytest.raises(SystemExit, match="unknown benchmark.*nope"):
        run_all.scripts("nope")


def _fake_run(run: Path, seconds: list[float], val: dict[int, float], test_pa: float | None) -> None:
    run.mkdir(parents=True)
    lines = ["epoch,step,lr,epoch_seconds,train_total,val_PA"]
    lines += [f"{e},{10 * e},0.001,{s},{1.0 / e},{val.get(e, '')}" for e, s in enumerate(seconds, 1)]
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    if test_pa is not None:
        (run / "eval" / "test").mkdir(parents=True)
        (run / "eval" / "test" / "metrics.json").write_text(json.dumps({"summary": {"overall": {"PA": test_pa}}}))


def test_compare_runs_sums_epochs_and_reads_the_validations(tmp_path, capsys):
    import compare_runs

    _fake_run(tmp_path / "a", [3.0, 1.0, 2.0], {2: 10.0, 3: 8.0}, 9.5)
    _fake_run(tmp_path / "b", [1.0, 1.0], {2: 12.5}, None)
    assert compare_runs.summary(compare_runs.read_run(tmp_path / "a")) == {
        "epochs": 3, "updates": 30, "train_s": 6.0, "median_epoch_s": 2.0, "last_val_PA": 8.0,
        "best_val_PA": 10.0, "test_PA": 9.5}
    png = tmp_path / "curves.png"
    assert compare_runs.main([f"old={tmp_path / 'a'}", f"new={tmp_path / 'b'}", "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "| old | 3 | 30 | 6.0 | 2.00 | 8.00 | 10.00 | 9.50 |" in out
    assert "| new | 2 | 20 | 2.0 | 1.00 | 12.50 | 12.50 | - |" in out
    assert png.stat().st_size > 1000
    with pytest.raises(FileNotFoundError, match="no metrics.csv"):
        compare_runs.read_run(tmp_path / "missing")


def test_profile_train_step_quick_times_every_phase(tmp_path):
    import profile_train_step

    out = tmp_path / "profile.json"
    assert profile_train_step.main(["--quick", "--out", str(out)]) == 0
    (row,) = load(out)["results"]
    phases = [row[f"{p}_ms"] for p in profile_train_step.PHASES]
    assert all(v >= 0 for v in phases) and row["step_ms"] == pytest.approx(sum(phases))
    assert row["step"] == "fp32" and row["bf16"] is False and row["compile"] is False
