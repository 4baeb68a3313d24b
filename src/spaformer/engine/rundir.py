"""The run directory of ``spaformer train``: may it be written, started again or resumed?

:func:`prepare_run_dir` is called once by the trainer (on the main process) before anything is
built, and applies, in this order:

1. **Where** (:func:`spaformer.safety.check_output_path`): the run directory is never the dataset,
   the current directory, the installed package, nor holds or lies inside the dataset.
2. **One writer** (:class:`spaformer.safety.DirLock`): the run directory's lock is held until
   training ends; a second ``train`` / ``--resume`` of the same directory fails at once.
3. **Fresh start**: a missing or empty directory is made and marked; one that holds a complete
   checkpoint needs ``--overwrite``, and then it is removed only when
   :func:`spaformer.safety.owns` proves it a run directory (its marker and nothing but run files);
   one holding files spaformer did not write is refused, with or without ``--overwrite``. A run
   directory of ours with no complete checkpoint (a run that stopped before its first save) is
   cleared and started again without ``--overwrite``: nothing in it can be resumed.
4. **Resume** (deletes nothing, so other files in the directory, e.g. a log, are allowed):
   :func:`spaformer.engine.checkpoint.recover_checkpoint` finishes or undoes an
   interrupted save of ``checkpoints/last`` and ``checkpoints/best``; then
   :func:`resume_differences` compares the config with the one the checkpoint was trained with, and
   any difference outside :data:`RESUME_MAY_CHANGE` is refused, listed key by key.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from spaformer import safety
from spaformer.engine import checkpoint as ckpt
from spaformer.engine.config import ExperimentConfig
from spaformer.models.registry import make_model_config

# Config keys a resumed run may change: how long it trains and how it runs, never what it learns.
RESUME_MAY_CHANGE = frozenset({
    "train.epochs", "train.progress", "train.threads", "train.device", "train.out_dir", "train.eval_batch_size",
    "data.num_workers",
    # How a step is computed, not what it computes: the fused pool and torch.compile give the same numbers, and bf16
    # (auto on CPUs with bf16 units) is a precision choice like the device.
    "train.bf16", "train.fused_pointnet_pool", "train.compile",
})


class ResumeMismatchError(ValueError):
    """``--resume`` with a config that differs from the run's in a key that may not change."""


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def resume_differences(
    saved: Mapping[str, Any],
    now: Mapping[str, Any],
    defaults: Mapping[str, Any] | None = None,
    same_data: Callable[[], bool] | None = None,
) -> list[str]:
    """``key: saved -> now`` for every config key that differs and may not change on resume (sorted).

    A key the saved config lacks (an option added to spaformer since) counts as its value in
    ``defaults``; a key the current config lacks (an option since removed) is ignored. ``data.path``
    may change when ``same_data()`` says the new path holds the same data (content hash).
    """
    def plain(d: Mapping[str, Any] | None) -> dict[str, Any]:  # as stored in JSON (tuples become lists)
        return _flat(json.loads(json.dumps(d or {}, default=str)))

    a, b, dflt = plain(saved), plain(now), plain(defaults)
    diffs = []
    for key in sorted(b):
        va, vb = a.get(key, dflt.get(key, "(unset)")), b[key]
        if va == vb or key in RESUME_MAY_CHANGE:
            continue
        if key == "data.path" and same_data is not None and same_data():
            continue
        diffs.append(f"{key}: {va!r} -> {vb!r}")
    return diffs


def has_checkpoint(run_dir: Path) -> bool:
    """Whether the run has a complete checkpoint (last or best), counting interrupted saves."""
    return any(ckpt.newest_complete(run_dir / "checkpoints" / name) is not None for name in ("last", "best"))


def prepare_run_dir(
    run_dir: Path, cfg: ExperimentConfig, *, resume: bool, overwrite: bool, data_hash: Callable[[], str]
) -> safety.DirLock:
    """Apply the rules of the module docstring to ``run_dir`` for experiment ``cfg``; return the run
    directory's lock (held). ``data_hash``: the dataset's content hash (computed only if needed)."""
    datasets = cfg.data.dataset_paths() if hasattr(cfg.data, "dataset_paths") else [cfg.data.path]
    safety.check_output_path(run_dir, "--run-dir", inputs=datasets)
    if run_dir.exists() and not run_dir.is_dir():
        raise safety.UnsafeOutputError(f"--run-dir {run_dir}: exists and is not a directory")
    existed = run_dir.exists()
    # A fresh start clears the directory, so it must be provably ours; a resume deletes nothing (it
    # rewrites only the run's own files), so a run directory that also holds e.g. a log file resumes.
    if not resume and existed and not safety.is_empty_dir(run_dir) and not safety.owns(run_dir, safety.RUN_DIR):
        raise safety.UnsafeOutputError(f"--run-dir {run_dir}: not a spaformer run directory "
                                       f"({safety.why_not_owned(run_dir, safety.RUN_DIR)}); nothing is written "
                                       f"into it; choose a new or empty directory")
    lock = safety.DirLock.acquire(run_dir, "--run-dir")
    try:
        if resume:
            _check_resume(run_dir, cfg, data_hash)
        else:
            _start_fresh(run_dir, overwrite, existed)
    except BaseException:
        lock.release()
        raise
    return lock


def _start_fresh(run_dir: Path, overwrite: bool, existed: bool) -> None:
    if existed and has_checkpoint(run_dir):
        if not overwrite:
            from spaformer.engine.trainer import RunExistsError

            raise RunExistsError(f"run directory {run_dir} already has checkpoints; pass --resume to continue it "
                                 f"or --overwrite to start again")
    for entry in list(run_dir.iterdir()):  # every entry is a run file (owns() said so): clear it
        if entry.name in (safety.LOCK, safety.MARKER):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    safety.write_marker(run_dir, safety.RUN_DIR, "spaformer train")


def _model_section(name: str, config: Mapping[str, Any]) -> dict[str, Any]:
    return {"model": {"name": name, **config}}


def _check_resume(run_dir: Path, cfg: ExperimentConfig, data_hash: Callable[[], str]) -> None:
    checkpoints = run_dir / "checkpoints"
    last = ckpt.recover_checkpoint(checkpoints / "last")
    ckpt.recover_checkpoint(checkpoints / "best")
    if last is None and (checkpoints / "last" / ckpt.META_FILE).is_file():
        last = checkpoints / "last"  # damaged, not interrupted: reading it says what is wrong with it
    if last is None:
        raise FileNotFoundError(f"cannot resume: {run_dir} has no complete checkpoints/last (the run stopped "
                                f"before its first checkpoint); start it again without --resume")
    _, meta = ckpt.read_checkpoint_meta(last)
    saved = meta.get("experiment")
    if isinstance(saved, dict):
        saved_hash = (meta.get("data") or {}).get("hash")
        name = cfg.model_name()
        # the model is compared by its resolved options (the checkpoint's), not as the config spelled it
        saved = {**{k: v for k, v in saved.items() if k != "model"},
                 **_model_section(meta["model"]["name"], meta["model"]["config"])}
        now = {**{k: v for k, v in cfg.to_dict().items() if k != "model"},
               **_model_section(name, dataclasses.asdict(cfg.model_config()))}
        try:
            model_defaults = dataclasses.asdict(make_model_config(name, {}))
        except (TypeError, ValueError):  # a model whose options have no defaults
            model_defaults = {}
        defaults = {**{k: v for k, v in ExperimentConfig().to_dict().items() if k != "model"},
                    **_model_section(name, model_defaults)}
        diffs = resume_differences(saved, now, defaults,
                                   lambda: saved_hash is not None and data_hash() == saved_hash)
        if diffs:
            allowed = ", ".join(sorted(RESUME_MAY_CHANGE))
            raise ResumeMismatchError(f"cannot resume {run_dir} with a changed config: {'; '.join(diffs)} (a resumed "
                                      f"run may change only {allowed}; start a new run for the rest)")
    if not (run_dir / safety.MARKER).exists() and safety.owns(run_dir, safety.RUN_DIR):
        safety.write_marker(run_dir, safety.RUN_DIR, "spaformer train")  # a run of an older spaformer
