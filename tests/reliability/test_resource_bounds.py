"""Issue 16, class 6: counts and sizes are checked against the machine and the files before
anything is allocated, with one-line errors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from spaformer import safety
from spaformer.engine import checkpoint as ckpt

from .conftest import assert_nothing_left, assert_one_line_error
from .test_bad_inputs import _two_parts


def _limit() -> int:
    return safety.PARALLEL_PER_CORE * safety.cpu_cores()


def _forged_npy(path: Path, shape: tuple[int, ...]) -> Path:
    """A .npy whose header claims ``shape`` float32 but holds 12 bytes of data."""
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": "<f4", "fortran_order": False, "shape": shape})
        f.write(b"\0" * 12)
    return path


def test_check_parallelism_by_hand(monkeypatch):
    monkeypatch.setattr(safety, "cpu_cores", lambda: 2)
    assert safety.check_parallelism(8, "--workers") == 8  # 4 per core, 2 cores
    with pytest.raises(ValueError, match=r"--workers 9: more than 4 per CPU core of this machine \(2 cores\); "
                                         r"use at most 8"):
        safety.check_parallelism(9, "--workers")


def test_too_many_synth_workers_is_refused_before_any_work(tmp_path, cli):
    out = tmp_path / "ds"
    res = cli("data", "synth", "--preset", "tiny", "--out", out, "--workers", 5000, "--quiet")
    assert_one_line_error(res, "data", "--workers 5000", f"use at most {_limit()}")
    assert_nothing_left(out)


def test_too_many_evaluation_threads_is_refused(trained_run, tiny_dataset_dir, tmp_path, cli):
    res = cli("evaluate", trained_run, tiny_dataset_dir, "--workers", 100000, "--no-progress",
              "--out", tmp_path / "report")
    assert_one_line_error(res, "evaluate", "--workers 100000", "per CPU core")
    assert_nothing_left(tmp_path / "report")


@pytest.mark.parametrize("key", ["train.threads", "data.num_workers"])
def test_too_many_training_threads_or_loader_workers_is_a_config_error(tiny_dataset_dir, tmp_path, cli, key):
    run = tmp_path / "run"
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", f"train.out_dir={run}", f"{key}=100000")
    assert_one_line_error(res, "train", f"{key} 100000", "per CPU core")
    assert_nothing_left(run)


def test_a_checkpoint_asking_for_a_huge_model_fails_before_allocating_it(run_copy, monkeypatch):
    best = run_copy / "checkpoints" / "best"
    meta = json.loads((best / "checkpoint.json").read_text())
    meta["model"]["config"]["d_model"] = 4096  # ~270 MB of weights asked for by a few bytes of JSON
    del meta["files"]
    (best / "checkpoint.json").write_text(json.dumps(meta))
    built_on: list[str] = []
    real_build = ckpt.build_model

    def recording_build(*args, **kwargs):
        built_on.append(torch.empty(0).device.type)  # "meta" inside the shape check
        return real_build(*args, **kwargs)

    monkeypatch.setattr(ckpt, "build_model", recording_build)
    loaded = ckpt.load_checkpoint(best)
    with pytest.raises(ckpt.CheckpointError, match=r"size mismatch .*checkpoint.json's model config asks for"):
        loaded.build_model()
    assert built_on == ["meta"]  # the real model was never built


def test_a_part_file_whose_header_claims_1e11_points_is_refused(trained_run, tmp_path, cli):
    parts = _two_parts(tmp_path)
    _forged_npy(parts[1], (10**11, 3))
    res = cli("assemble", trained_run, *parts, "--out", tmp_path / "asm")
    assert_one_line_error(res, "assemble", "p1.npy", "claims an array of shape (100000000000, 3)",
                          "holds 12 bytes")
    assert_nothing_left(tmp_path / "asm")


def test_forged_npy_headers_by_hand(tmp_path):
    safety.check_npy_size(_forged_npy(tmp_path / "ok.npy", (1, 3)))  # 12 bytes claimed, 12 held
    with pytest.raises(ValueError, match=r"\(2, 3\) \(24 bytes\) but the file holds 12 bytes"):
        safety.check_npy_size(_forged_npy(tmp_path / "short.npy", (2, 3)))
    np.save(tmp_path / "real.npy", np.zeros((5, 3), np.float32))
    safety.check_npy_size(tmp_path / "real.npy")


def test_points_per_part_beyond_the_limit_is_refused_before_sampling(trained_run, run_copy, tmp_path, cli):
    parts = _two_parts(tmp_path)
    res = cli("assemble", trained_run, *parts, "--points", 1_000_000_000, "--out", tmp_path / "a")
    assert_one_line_error(res, "assemble", "--points 1000000000: more than 100,000 points per part")
    for name in ("best", "last"):  # a checkpoint that asks for 1e10 points per part
        f = run_copy / "checkpoints" / name / "checkpoint.json"
        meta = json.loads(f.read_text())
        meta["data"]["points_per_part"] = 10**10
        f.write_text(json.dumps(meta))
    res = cli("assemble", run_copy, *parts, "--out", tmp_path / "b")
    assert_one_line_error(res, "assemble", "checkpoint.json: data.points_per_part 10000000000")
    assert_nothing_left(tmp_path / "a")
    assert_nothing_left(tmp_path / "b")


def test_a_dgl_contact_matrix_whose_header_claims_298_gib_is_refused(tmp_path):
    from spaformer.data.importers.common import load_pickled_npy

    forged = _forged_npy(tmp_path / "pairs_with_contact_points_1_level3.npy", (20_000, 20_000, 200))
    with pytest.raises(ValueError, match=r"pairs_with_contact_points_1_level3.npy: its header claims an array of "
                                         r"shape \(20000, 20000, 200\) \(320,000,000,000 bytes\)"):
        load_pickled_npy(forged, trust_pickle=False)


def _argparse_error(capsys, *args: object) -> tuple[int, str]:
    """Run ``spaformer ARGS`` expecting an argument error: (exit code, stripped stderr)."""
    from spaformer.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return int(exc.value.code), capsys.readouterr().err.strip()


@pytest.mark.parametrize("command", [["data", "synth", "--preset", "tiny", "--quiet"], ["data", "meshes", "meshes"]])
def test_build_points_beyond_the_limit_are_refused_before_any_work(tmp_path, capsys, command):
    (tmp_path / "meshes").mkdir()
    out = tmp_path / "ds"
    code, err = _argparse_error(capsys, *command, "--out", out, "--workers", 1, "--points",
                                safety.MAX_POINTS_PER_PART + 1)
    assert code == 2 and "\n" not in err, err
    assert f"error: argument --points: {safety.MAX_POINTS_PER_PART + 1}: more than 100,000 points per part" in err, err
    assert_nothing_left(out)


def test_build_points_limit_by_hand():
    from spaformer.cli.options import points_per_part

    assert points_per_part("100000") == 100_000 == safety.MAX_POINTS_PER_PART
    for text, words in [("100001", "more than 100,000"), ("0", "must be >= 1, got 0"), ("1e9", "got '1e9'")]:
        with pytest.raises(argparse.ArgumentTypeError, match=words):
            points_per_part(text)
