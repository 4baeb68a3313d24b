"""Issue 16, classes 2-5 through ``spaformer train``: a crash mid-save, a full disk, a diverging
loss, a changed config on ``--resume``, two writers of one run directory."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from spaformer.engine import checkpoint as ckpt
from spaformer.engine.divergence import EXPLODE_FACTOR, DivergenceError, DivergenceGuard
from spaformer.safety import DirLock

from .conftest import TINY_MODEL, assert_one_line_error
from .test_checkpoint_protocol import Killed

TINY_TRAIN = [*TINY_MODEL, "train.progress=false", "train.threads=1", "train.batch_size=1", "train.val_every=1",
              "loss.matching_points=16"]


def _train(cli, data: Path, run: Path, *extra: object):
    return cli("train", "quickstart", f"data.path={data}", f"train.out_dir={run}", *TINY_TRAIN, *extra)


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return load_file(str(run / "checkpoints" / "last" / "model.safetensors"))


def _last_epoch(run: Path) -> int:
    return int(json.loads((run / "checkpoints" / "last" / "checkpoint.json").read_text())["epoch"])


@pytest.fixture(scope="module")
def reference_two_epochs(tiny_dataset_dir, tmp_path_factory) -> Path:
    from spaformer.cli import main

    run = tmp_path_factory.mktemp("reference") / "run"
    assert main(["train", "quickstart", f"data.path={tiny_dataset_dir}", f"train.out_dir={run}", *TINY_TRAIN,
                 "train.epochs=2"]) == 0
    return run


def _same_weights(a: Path, b: Path) -> None:
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


# -- class 2: a crash at the wrong moment ---------------------------------------------------------

def test_resume_after_the_earlier_codes_kill_between_its_renames(reference_two_epochs, tiny_dataset_dir,
                                                                 tmp_path, cli):
    """The issue's reproduction: best, last.old, last.tmp and no last; --resume used to fail."""
    run = tmp_path / "run"
    assert _train(cli, tiny_dataset_dir, run, "train.epochs=1").code == 0
    last = run / "checkpoints" / "last"
    os.replace(last, last.with_name("last.old"))
    shutil.copytree(last.with_name("last.old"), last.with_name("last.tmp"))
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=2", "--resume")
    assert res.code == 0, res.err
    assert sorted(os.listdir(run / "checkpoints")) == ["best", "last"]
    assert _last_epoch(run) == 1
    _same_weights(run, reference_two_epochs)


def test_kill_between_the_renames_of_a_save_then_resume_gives_the_uninterrupted_weights(
        reference_two_epochs, tiny_dataset_dir, tmp_path, cli, monkeypatch):
    run = tmp_path / "run"
    real_save = ckpt.save_checkpoint

    def save_killed_in_epoch_two(path, model, meta, *args, **kwargs):  # epoch 2's save of last: killed mid-swap
        if Path(path).name != "last" or meta["epoch"] != 1:
            return real_save(path, model, meta, *args, **kwargs)
        replaces, real_replace = [], os.replace

        def replace(a, b):
            replaces.append((a, b))
            if len(replaces) == 2:  # after last -> last.old, before last.tmp -> last: the process dies
                raise Killed
            return real_replace(a, b)

        with monkeypatch.context() as m:
            m.setattr(os, "replace", replace)
            return real_save(path, model, meta, *args, **kwargs)

    monkeypatch.setattr(ckpt, "save_checkpoint", save_killed_in_epoch_two)
    with pytest.raises(Killed):
        _train(cli, tiny_dataset_dir, run, "train.epochs=2")
    monkeypatch.setattr(ckpt, "save_checkpoint", real_save)
    assert not (run / "checkpoints" / "last").exists()  # the moment the earlier code could not recover from
    assert {"last.old", "last.tmp"} <= set(os.listdir(run / "checkpoints"))
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=2", "--resume")
    assert res.code == 0, res.err
    assert _last_epoch(run) == 1
    _same_weights(run, reference_two_epochs)


def test_full_disk_at_the_first_checkpoint_is_one_line_and_the_run_can_start_again(tiny_dataset_dir, tmp_path,
                                                                                   cli, monkeypatch):
    run = tmp_path / "run"
    real_write = ckpt._write_file

    def disk_full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ckpt, "_write_file", disk_full)
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=1")
    assert_one_line_error(res, "train", str(run / "checkpoints" / "best"), "could not save the checkpoint",
                          "No space left on device")
    assert os.listdir(run / "checkpoints") == []  # no temporaries
    monkeypatch.setattr(ckpt, "_write_file", real_write)
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=1", "--resume")
    assert_one_line_error(res, "train", "no complete checkpoints/last", "without --resume")
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=1")  # not stuck: the same command works now
    assert res.code == 0, res.err
    assert _last_epoch(run) == 0


def test_overflowing_lr_stops_on_one_line_and_leaves_a_run_dir_that_starts_again(tiny_dataset_dir, tmp_path, cli):
    run = tmp_path / "run"  # optim.lr=inf itself is a config error (test_bad_inputs.py); 1e30 overflows
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=1", "optim.lr=1e30")
    assert_one_line_error(res, "train", "training diverged at epoch 1, step 2", "no checkpoint had been saved")
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=1")
    assert res.code == 0, res.err


# -- class 3: divergence is not saved as best -----------------------------------------------------

def test_the_explosion_rule_by_hand():
    guard = DivergenceGuard(Path("ckpt"))
    guard.check_step(torch.tensor(2.0), 1, 1)  # the first loss is the reference
    assert guard.reference == 2.0
    guard.check_step(torch.tensor(1e6), 1, 2)  # a single step may spike; the epoch mean decides
    params = [torch.zeros(3)]
    guard.check_epoch(EXPLODE_FACTOR * 2.0, 1, params)  # exactly 100 x the reference: still training
    with pytest.raises(DivergenceError, match=r"epoch 2: the mean training loss 200\.1 exploded"):
        guard.check_epoch(200.1, 2, params)
    with pytest.raises(DivergenceError, match="epoch 3, step 7: the training loss became nan"):
        guard.check_step(torch.tensor(float("nan")), 3, 7)
    with pytest.raises(DivergenceError, match="epoch 4: a model weight became NaN"):
        guard.check_epoch(1.0, 4, [torch.tensor([0.0, float("inf")])])
    # a resumed run keeps its reference; a checkpoint of the earlier code: its first epoch's mean loss
    assert DivergenceGuard.from_checkpoint("c", {"loss_reference": 3.5}).reference == 3.5
    assert DivergenceGuard.from_checkpoint("c", {"history": [{"train_total": 4.0}]}).reference == 4.0
    assert DivergenceGuard.from_checkpoint("c", {}).reference is None


def test_an_exploding_loss_stops_training_and_keeps_the_last_good_checkpoint_as_best(tiny_dataset_dir, tmp_path,
                                                                                   cli, monkeypatch):
    import spaformer.engine.trainer as trainer_mod

    real_loss, calls = trainer_mod.assembly_loss, []

    def loss_that_explodes_in_epoch_two(*args, **kwargs):  # finite, only huge: NaN checks do not see it
        calls.append(1)
        losses = real_loss(*args, **kwargs)
        if len(calls) > 2:  # 2 train shapes, batch 1: step 3 is in epoch 2
            losses = {k: v * 1e6 for k, v in losses.items()}
        return losses

    monkeypatch.setattr(trainer_mod, "assembly_loss", loss_that_explodes_in_epoch_two)
    run = tmp_path / "run"
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=3")
    assert_one_line_error(res, "train", "training diverged at epoch 2", "exploded", "last good checkpoint")
    for name in ("best", "last"):
        meta = json.loads((run / "checkpoints" / name / "checkpoint.json").read_text())
        assert meta["epoch"] == 0, name  # epoch 1 (0-based 0) is kept; the diverged epoch 2 is never saved


def test_a_huge_learning_rate_saves_nothing_as_best(tiny_dataset_dir, tmp_path, cli):
    run = tmp_path / "run"
    res = _train(cli, tiny_dataset_dir, run, "train.epochs=2", "optim.lr=1e9")
    assert_one_line_error(res, "train", "training diverged at epoch 1")
    assert ckpt.newest_complete(run / "checkpoints" / "best") is None


# -- class 5: resume does not silently change the experiment --------------------------------------

@pytest.fixture
def one_epoch_run(tiny_dataset_dir, tmp_path, cli) -> Path:
    run = tmp_path / "run"
    assert _train(cli, tiny_dataset_dir, run, "train.epochs=1").code == 0
    return run


@pytest.mark.parametrize("change, shown", [
    (["optim.lr=0.1"], "optim.lr: 0.001 -> 0.1"),
    (["model.d_model=64"], "model.d_model: 32 -> 64"),
    (["loss.rotation=1", "train.seed=5"], "loss.rotation: 10.0 -> 1.0; train.seed: 0 -> 5"),
])
def test_resume_with_a_changed_config_lists_the_differences_and_refuses(one_epoch_run, tiny_dataset_dir, cli,
                                                                      change, shown):
    before = _weights(one_epoch_run)
    res = _train(cli, tiny_dataset_dir, one_epoch_run, "train.epochs=2", *change, "--resume")
    assert_one_line_error(res, "train", "cannot resume", shown, "may change only", "train.epochs")
    assert _last_epoch(one_epoch_run) == 0
    assert all(torch.equal(v, _weights(one_epoch_run)[k]) for k, v in before.items())


def test_resume_on_other_data_is_refused_but_the_same_data_moved_is_allowed(one_epoch_run, tiny_dataset_dir,
                                                                           tiny_shapes, tmp_path, cli):
    from spaformer.data.store import write_dataset

    other = write_dataset(tmp_path / "other", tiny_shapes[:3], {"train": ["table_a"], "val": ["pair_a"],
                                                                "test": ["table_b"]})
    res = _train(cli, other, one_epoch_run, "train.epochs=2", "--resume")
    assert_one_line_error(res, "train", "data.path:", str(other))
    moved = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "moved"))
    res = _train(cli, moved, one_epoch_run, "train.epochs=2", "--resume", "train.device=cpu", "data.num_workers=0")
    assert res.code == 0, res.err
    assert _last_epoch(one_epoch_run) == 1


# -- class 4: one writer per run directory ---------------------------------------------------------

def test_a_second_trainer_of_one_run_directory_is_refused_at_once(one_epoch_run, tiny_dataset_dir, cli):
    with DirLock.acquire(one_epoch_run, "--run-dir"):  # as another process training it would hold it
        res = _train(cli, tiny_dataset_dir, one_epoch_run, "train.epochs=2", "--resume")
        assert_one_line_error(res, "train", str(one_epoch_run), "in use by another spaformer process",
                              f"pid {os.getpid()}")
    assert _last_epoch(one_epoch_run) == 0
    res = _train(cli, tiny_dataset_dir, one_epoch_run, "train.epochs=2", "--resume")  # released: it goes on
    assert res.code == 0, res.err


def test_a_second_evaluation_into_one_report_is_refused_at_once(trained_run, tiny_dataset_dir, tmp_path, cli):
    out = tmp_path / "report"
    args = ("evaluate", trained_run, tiny_dataset_dir, "--out", out, "--no-progress", "--device", "cpu")
    with DirLock.beside(out, "--out"):  # as another evaluation writing it would hold it
        res = cli(*args)
        assert_one_line_error(res, "evaluate", str(out), "in use by another spaformer process")
    assert not out.exists()
    assert cli(*args).code == 0
    assert sorted(p.name for p in out.iterdir()) == [".spaformer-output.json", "metrics.json", "metrics.md"]


def test_a_run_of_the_earlier_code_with_a_log_file_in_it_resumes(one_epoch_run, tiny_dataset_dir, cli):
    """Like a long run started before this code: no marker, no files record, and the user's log inside."""
    (one_epoch_run / ".spaformer-output.json").unlink()
    for name in ("best", "last"):
        f = one_epoch_run / "checkpoints" / name / "checkpoint.json"
        meta = json.loads(f.read_text())
        del meta["files"], meta["loss_reference"]
        f.write_text(json.dumps(meta))
    (one_epoch_run / "train.log").write_text("epoch 1 ...")
    res = _train(cli, tiny_dataset_dir, one_epoch_run, "train.epochs=2", "--resume")
    assert res.code == 0, res.err
    assert _last_epoch(one_epoch_run) == 1
    assert (one_epoch_run / "train.log").read_text() == "epoch 1 ..."
    res = _train(cli, tiny_dataset_dir, one_epoch_run, "train.epochs=2", "--overwrite")  # but never deleted
    assert_one_line_error(res, "train", "not a spaformer run directory", "train.log")
