"""Class 2 of issue 16: a checkpoint save stopped at any step leaves a run that resumes.

The save is run once with every filesystem call it makes recorded (``os.mkdir``, ``os.open``,
``os.write``, ``os.fsync``, ``os.replace``, ``os.unlink``, ``os.rmdir``); then once per recorded
call with that call failing, either as a SIGKILL would (a write stops half-way and from then on
nothing reaches the disk: no clean-up runs) or as a full disk would (that call raises ENOSPC, the
rest work). After each, the newest complete checkpoint must be exactly the previous one or exactly
the new one (the new one precisely when the failing call came after the new checkpoint.json was
written whole), readable with its training state, and recovery plus a further save must work.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest
import torch
from torch import nn

from spaformer.engine import checkpoint as ckpt
from spaformer.engine.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_training_state,
    newest_complete,
    recover_checkpoint,
    save_checkpoint,
)

OPS = ("mkdir", "open", "write", "fsync", "replace", "unlink", "rmdir")


class Killed(BaseException):
    """The process died here (not an Exception: no ``except Exception`` clean-up may run)."""


class FaultyDisk:
    """Wraps the ``os`` calls of OPS: records each call (name, path relative to ``root``) and makes
    call number ``fail_at`` fail as ``mode`` says ("kill" or "full")."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, root: Path, fail_at: int | None = None, mode: str = "kill"):
        self.root = str(root)
        self.calls: list[tuple[str, str]] = []
        self.fail_at, self.mode, self.dead = fail_at, mode, False
        self._fd_paths: dict[int, str] = {}
        for name in OPS:
            monkeypatch.setattr(os, name, self._wrap(name, getattr(os, name)))

    def _wrap(self, name: str, real):
        def call(*args, **kwargs):
            if self.dead:
                raise Killed
            fd_call = isinstance(args[0], int)  # write/fsync take a descriptor: name its file
            target = self._fd_paths.get(args[0], "?") if fd_call else os.path.relpath(args[0], self.root)
            index = len(self.calls)
            self.calls.append((name, target))
            if index == self.fail_at:
                if name == "write":  # half the bytes reach the file, then the failure
                    real(args[0], bytes(args[1])[: len(args[1]) // 2])
                if self.mode == "kill":
                    self.dead = True
                    raise Killed
                raise OSError(errno.ENOSPC, "No space left on device")
            result = real(*args, **kwargs)
            if name == "open":
                self._fd_paths[result] = target
            return result

        return call


def _model(seed: int) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(3, 16), nn.ReLU(), nn.Linear(16, 7))


def _training_state(seed: int) -> dict:
    return {"optimizer": {"step": torch.tensor(float(seed)), "m": torch.full((5,), float(seed))},
            "rng": torch.manual_seed(seed).get_state()}


def _save(path: Path, epoch: int) -> None:
    save_checkpoint(path, _model(epoch), {"model": {"name": "mlp", "config": {}}, "epoch": epoch, "step": 10 * epoch},
                    _training_state(epoch))


def _assert_is_epoch(path: Path, epoch: int) -> None:
    """The checkpoint ``path`` resolves to holds exactly the weights and state saved for ``epoch``."""
    loaded = load_checkpoint(path)
    assert loaded.meta["epoch"] == epoch
    for k, v in _model(epoch).state_dict().items():
        assert torch.equal(loaded.state_dict[k], v), k
    state = load_training_state(path)
    assert torch.equal(state["optimizer"]["m"], _training_state(epoch)["optimizer"]["m"])


def _recorded_calls(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, first: bool) -> list[tuple[str, str]]:
    ref = tmp_path / "reference" / "last"
    if not first:
        _save(ref, 1)
    with monkeypatch.context() as m:
        disk = FaultyDisk(m, ref.parent)
        _save(ref, 2)
    shutil.rmtree(ref.parent)
    return disk.calls


def _commit_index(calls: list[tuple[str, str]]) -> int:
    """The index of the last write of the new checkpoint's checkpoint.json (its commit record)."""
    return max(i for i, (name, target) in enumerate(calls) if name == "write" and target.endswith(
        os.path.join("last.tmp", "checkpoint.json")))


@pytest.mark.parametrize("first", [False, True], ids=["replacing", "first_save"])
def test_the_save_makes_every_kind_of_filesystem_call(tmp_path, monkeypatch, first):
    calls = _recorded_calls(tmp_path, monkeypatch, first)
    kinds = {name for name, _ in calls}
    expected = {"mkdir", "open", "write", "fsync", "replace"} | ({"unlink", "rmdir"} if not first else set())
    assert expected <= kinds, kinds  # so the injection below fails each kind of step at least once
    assert len(calls) >= (20 if not first else 10)


@pytest.mark.parametrize("mode", ["kill", "full"])
def test_a_save_stopped_at_any_step_keeps_the_previous_or_the_new_checkpoint(tmp_path, monkeypatch, mode):
    calls = _recorded_calls(tmp_path, monkeypatch, first=False)
    commit = _commit_index(calls)
    for k in range(len(calls)):
        root = tmp_path / f"{mode}{k}"
        last = root / "last"
        _save(last, 1)
        with monkeypatch.context() as m:
            disk = FaultyDisk(m, root, fail_at=k, mode=mode)
            try:
                _save(last, 2)
                stopped = None
            except Killed:
                stopped = "killed"
            except CheckpointError as e:
                stopped = str(e)
        assert disk.calls[k] == calls[k], (k, disk.calls[k], calls[k])  # the same step failed as planned
        # the new checkpoint survives when it was whole before the failure, or when the failure was
        # harmless (ENOSPC on mkdir of an existing directory or on a directory fsync) and the save went on
        expect = 2 if k > commit or stopped is None else 1
        where = f"{mode} at call {k} {calls[k]}"
        if mode == "full" and stopped is not None:
            assert "No space left on device" in stopped and str(last) in stopped and "\n" not in stopped, where
        if mode == "kill":
            assert stopped == "killed", where
        # a reader (evaluate, assemble) reads the newest complete checkpoint without repairing anything
        assert newest_complete(last) is not None, where
        _assert_is_epoch(last, expect)
        if mode == "full":  # the failed save cleaned up: the checkpoint is in place, no temporaries
            assert sorted(os.listdir(root)) == ["last"], where
        # what --resume does: recover, read, go on saving
        assert recover_checkpoint(last) == last, where
        assert sorted(os.listdir(root)) == ["last"], where
        _assert_is_epoch(last, expect)
        _save(last, 3)
        _assert_is_epoch(last, 3)
        assert sorted(os.listdir(root)) == ["last"], where


@pytest.mark.parametrize("mode", ["kill", "full"])
def test_a_first_save_stopped_at_any_step_leaves_no_checkpoint_or_the_whole_one(tmp_path, monkeypatch, mode):
    calls = _recorded_calls(tmp_path, monkeypatch, first=True)
    commit = _commit_index(calls)
    for k in range(len(calls)):
        root = tmp_path / f"{mode}{k}"
        last = root / "last"
        with monkeypatch.context() as m:
            FaultyDisk(m, root, fail_at=k, mode=mode)
            try:
                _save(last, 2)
            except (Killed, CheckpointError):
                pass
        where = f"{mode} at call {k} {calls[k]}"
        if k > commit:
            _assert_is_epoch(last, 2)
        else:
            assert newest_complete(last) is None, where
            with pytest.raises(CheckpointError):
                load_checkpoint(last)
        recover_checkpoint(last)
        left = sorted(os.listdir(root)) if root.exists() else []
        assert left == (["last"] if k > commit else []), where


def _state_of_the_old_code_killed_between_its_renames(last: Path) -> None:
    """What a SIGKILL between the two renames of the earlier save left (issue 16): ``last.old`` (the
    previous checkpoint), ``last.tmp`` (the new one, complete) and no ``last``."""
    os.replace(last, last.with_name("last.old"))
    shutil.copytree(last.with_name("last.old"), last.with_name("last.tmp"))


def test_readers_and_recovery_handle_every_leftover_state(tmp_path):
    # (leftovers, the epoch that must be read): each state a save of this or the earlier code can leave
    cases = {
        "tmp_and_old_no_last": (lambda d: (os.replace(d / "last", d / "last.old"), _save(d / "tmp_src", 2),
                                           os.replace(d / "tmp_src", d / "last.tmp")), 2),
        "old_only": (lambda d: os.replace(d / "last", d / "last.old"), 1),
        "partial_tmp": (lambda d: (_save(d / "tmp_src", 2), os.replace(d / "tmp_src", d / "last.tmp"),
                                   (d / "last.tmp" / "training.pt").write_bytes(b"trunc")), 1),
        "json_half_written_in_tmp": (lambda d: (_save(d / "tmp_src", 2), os.replace(d / "tmp_src", d / "last.tmp"),
                                                (d / "last.tmp" / "checkpoint.json").write_text('{"form')), 1),
        "half_deleted_old": (lambda d: (_save(d / "old_src", 0), os.replace(d / "old_src", d / "last.old"),
                                        (d / "last.old" / "checkpoint.json").unlink()), 1),
    }
    for name, (make, epoch) in cases.items():
        d = tmp_path / name
        _save(d / "last", 1)
        make(d)
        _assert_is_epoch(d / "last", epoch)
        assert recover_checkpoint(d / "last") == d / "last"
        assert sorted(os.listdir(d)) == ["last"], name
        _assert_is_epoch(d / "last", epoch)


def test_checkpoints_of_the_earlier_code_and_shipped_weights_still_load(tmp_path):
    from spaformer.engine.weights import shipped_checkpoint, shipped_names

    for name in shipped_names():  # written without the files record
        d = shipped_checkpoint(name)
        assert ckpt.is_complete(d)
        assert load_checkpoint(d).path == d
    legacy = tmp_path / "run" / "checkpoints" / "last"
    _save(legacy, 4)
    meta = json.loads((legacy / "checkpoint.json").read_text())
    del meta["files"]  # as the earlier code wrote it
    (legacy / "checkpoint.json").write_text(json.dumps(meta))
    _assert_is_epoch(tmp_path / "run", 4)  # a run directory resolves to its (only) last checkpoint
    assert recover_checkpoint(legacy) == legacy
