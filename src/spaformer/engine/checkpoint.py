"""Checkpoints: a directory with the weights in safetensors and everything else in JSON.

::

    checkpoint.json     {"format": "spaformer-checkpoint", "version": 1, "model": {"name", "config"},
                         "epoch", "step", "metrics", "experiment", "versions",
                         "files": {"model.safetensors": bytes, "training.pt": bytes}, ...}
    model.safetensors   the model's state dict (tensors only: nothing can execute on load)
    training.pt         optional: optimizer, scheduler and RNG states, read with
                        ``torch.load(weights_only=True)`` (tensors and plain containers only)

Pickled checkpoints (``.pt``/``.pth`` files of other code) are refused, never unpickled.

The save protocol (one home: :func:`save_checkpoint`, :func:`recover_checkpoint`)
------------------------------------------------------------------------------
A checkpoint ``D`` has two temporary siblings, ``D.tmp`` (the save in progress) and ``D.old`` (the
checkpoint it replaces). A directory is **complete** when its ``checkpoint.json`` parses and every
file its ``files`` entry lists exists with that size (``checkpoint.json`` is written last, after the
other files are fsynced, so it is the commit record; a checkpoint written before ``files`` existed
is complete when it has ``model.safetensors``). A save is:

1. :func:`recover_checkpoint` (below) puts the leftovers of an interrupted earlier save in order;
2. write ``D.tmp``: ``model.safetensors``, ``training.pt``, then ``checkpoint.json``, each fsynced;
3. rename ``D`` to ``D.old``; rename ``D.tmp`` to ``D``; fsync the parent directory;
4. delete ``D.old``, its ``checkpoint.json`` first (so a half-deleted directory is never complete).

Whatever instant a save stops at (SIGKILL, a full disk, an exception), the newest complete one of
``D.tmp``, ``D``, ``D.old`` (in that order: a complete ``D.tmp`` is always the newest) holds either
the previous or the new checkpoint. Readers (:func:`resolve_checkpoint_dir`) read that one without
changing anything; :func:`recover_checkpoint` (run by ``--resume`` and by every save) moves it to
``D`` and deletes the other two.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from safetensors.torch import save as safetensors_bytes
from torch import nn

from spaformer import safety
from spaformer.data.orders import ORDER_PATTERNS
from spaformer.models.registry import build_model, make_model_config
from spaformer.provenance import provenance

CHECKPOINT_FORMAT = "spaformer-checkpoint"
CHECKPOINT_VERSION = 1
META_FILE = "checkpoint.json"  # written last: the commit record of a checkpoint directory
TMP_SUFFIX, OLD_SUFFIX = ".tmp", ".old"


class CheckpointError(ValueError):
    """A checkpoint is missing, of another format/version/model, or unsafe to load."""


@dataclass
class Checkpoint:
    """A loaded checkpoint: its directory, metadata and model weights."""

    path: Path
    meta: dict[str, Any]
    state_dict: dict[str, torch.Tensor]

    @property
    def model_name(self) -> str:
        return str(self.meta["model"]["name"])

    @property
    def model_config(self) -> dict[str, Any]:
        return dict(self.meta["model"]["config"])

    def build_model(self) -> nn.Module:
        """The model with these weights (strict: every tensor must match)."""
        try:
            cfg = make_model_config(self.model_name, self.model_config)
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{self.path}: its model config does not fit this spaformer ({e})") from e
        self._check_shapes_before_building(cfg)
        model = build_model(self.model_name, cfg)
        try:
            model.load_state_dict(self.state_dict, strict=True)
        except RuntimeError as e:
            lines = [line.strip() for line in str(e).splitlines() if line.strip()]
            detail = (lines[1] if len(lines) > 1 else lines[0])[:200]  # line 0 only says "Error(s) in ..."
            raise CheckpointError(f"{self.path}: weights do not fit model {self.model_name!r} ({detail})") from e
        return model


    def _check_shapes_before_building(self, cfg: Any) -> None:
        """Compare the config's tensor shapes with the weights on the ``meta`` device (no memory is
        allocated), so a small checkpoint.json asking for a huge model fails before allocating it."""
        try:
            with torch.device("meta"):
                shapes = {k: tuple(v.shape) for k, v in build_model(self.model_name, cfg).state_dict().items()}
        except Exception:  # noqa: BLE001 - a model that cannot be built on meta: the real build checks
            return
        for key, shape in shapes.items():
            have = self.state_dict.get(key)
            if have is None:
                raise CheckpointError(f"{self.path}: weights do not fit model {self.model_name!r} (tensor {key!r} "
                                      f"of shape {shape} is missing from model.safetensors)")
            if tuple(have.shape) != shape:
                raise CheckpointError(f"{self.path}: weights do not fit model {self.model_name!r} (size mismatch "
                                      f"for {key}: model.safetensors has {tuple(have.shape)}, checkpoint.json's "
                                      f"model config asks for {shape})")


def versions() -> dict[str, object]:
    """Versions and git commit of the code writing a checkpoint (:mod:`spaformer.provenance`)."""
    return provenance()


def model_meta(model_name: str, model_config: Any) -> dict[str, Any]:
    cfg = dataclasses.asdict(model_config) if dataclasses.is_dataclass(model_config) else dict(model_config)
    return {"name": model_name, "config": cfg}


# -- the save protocol (see the module docstring) ------------------------------------------------
def _sibling(d: Path, suffix: str) -> Path:
    return d.with_name(d.name + suffix)


def _write_file(path: Path, data: bytes) -> None:
    """Create ``path`` (it must not exist), write ``data`` and fsync it."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(d: Path) -> None:
    """Make a directory's entries (renames, new files) durable, where the OS allows opening one."""
    try:
        fd = os.open(d, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; nothing more can be done there
    finally:
        os.close(fd)


def _discard(d: Path) -> None:
    """Delete a checkpoint directory, its commit record first (so it is never half-complete)."""
    if d.is_symlink() or d.is_file():
        os.unlink(d)
        return
    if not d.exists():
        return
    if (d / META_FILE).exists():
        os.unlink(d / META_FILE)
    for root, dirs, files in os.walk(d, topdown=False):
        for name in files:
            os.unlink(os.path.join(root, name))
        for name in dirs:
            sub = os.path.join(root, name)
            os.unlink(sub) if os.path.islink(sub) else os.rmdir(sub)
    os.rmdir(d)


def is_complete(d: str | os.PathLike) -> bool:
    """Whether ``d`` is a whole checkpoint: its checkpoint.json parses and names every file it lists
    with the right size (one written before the ``files`` record: it has model.safetensors)."""
    d = Path(d)
    if d.is_symlink() or not d.is_dir():
        return False
    try:
        meta = json.loads((d / META_FILE).read_bytes())
    except (OSError, ValueError):
        return False
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        return False
    files = meta.get("files")
    if files is None:  # written by spaformer before the files record existed
        return (d / "model.safetensors").is_file()
    if not isinstance(files, dict) or "model.safetensors" not in files:
        return False
    for name, size in files.items():
        f = d / str(name)
        try:
            if Path(str(name)).name != name or not f.is_file() or f.stat().st_size != size:
                return False
        except OSError:
            return False
    return True


def newest_complete(d: str | os.PathLike) -> Path | None:
    """The newest complete one of ``d.tmp``, ``d``, ``d.old`` (None: there is no checkpoint ``d``).
    Read-only: safe while another process saves."""
    d = Path(d)
    for cand in (_sibling(d, TMP_SUFFIX), d, _sibling(d, OLD_SUFFIX)):
        if is_complete(cand):
            return cand
    return None


def recover_checkpoint(path: str | os.PathLike) -> Path | None:
    """Finish or undo an interrupted save of checkpoint ``path``: afterwards ``path`` holds the newest
    complete checkpoint there was (None when there was none) and ``path.tmp`` / ``path.old`` are gone.

    Safe to stop at any instant and to run again (every state it passes through is one that
    :func:`newest_complete` reads the same way). Run by the writer only (``--resume``, each save).
    """
    d = Path(path)
    tmp, old = _sibling(d, TMP_SUFFIX), _sibling(d, OLD_SUFFIX)
    best = newest_complete(d)
    if best == tmp:  # the interrupted save got as far as writing the whole new checkpoint: finish it
        if d.exists() or d.is_symlink():
            _discard(old)
            os.replace(d, old)
        os.replace(tmp, d)
        _fsync_dir(d.parent)
    elif best == old:  # the save stopped after moving the previous checkpoint aside: move it back
        _discard(tmp)
        if d.exists() or d.is_symlink():
            _discard(d)  # incomplete
        os.replace(old, d)
        _fsync_dir(d.parent)
    _discard(tmp)
    _discard(old)
    return d if best is not None else None


def save_checkpoint(
    path: str | os.PathLike,
    model: nn.Module,
    meta: dict[str, Any],
    training_state: dict[str, Any] | None = None,
    attachments: dict[str, dict[str, bytes]] | None = None,
) -> Path:
    """Write a checkpoint directory by the save protocol of the module docstring: stopped at any
    instant, the newest complete checkpoint is the previous or the new one. ``meta`` must hold
    ``model`` (see :func:`model_meta`). ``attachments``: sub-directory name -> its files (name ->
    bytes, e.g. another checkpoint's :func:`checkpoint_files`), saved inside this one in the same
    atomic write (the ``order_predictor/`` a run trained with). An OSError (a full disk) raises
    CheckpointError naming the checkpoint; the previous checkpoint is kept."""
    out = Path(path)
    tmp = _sibling(out, TMP_SUFFIX)
    old = _sibling(out, OLD_SUFFIX)
    # Serialise in memory first: an error there (an unsaveable tensor) changes nothing on disk.
    state = {k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items()}
    blobs = {"model.safetensors": safetensors_bytes(state)}
    if training_state is not None:
        buf = io.BytesIO()
        torch.save(training_state, buf)
        blobs["training.pt"] = buf.getvalue()
    full = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "versions": versions(), **meta,
            "files": {name: len(data) for name, data in blobs.items()}}
    record = (json.dumps(full, indent=1, sort_keys=True) + "\n").encode()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        recover_checkpoint(out)
        os.mkdir(tmp)
        for name, data in blobs.items():
            _write_file(tmp / name, data)
        for sub, files in (attachments or {}).items():
            os.mkdir(tmp / sub)
            for name, data in files.items():
                _write_file(tmp / sub / name, data)
            _fsync_dir(tmp / sub)
        _write_file(tmp / META_FILE, record)  # the commit record: from here on tmp is complete
        _fsync_dir(tmp)
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        _fsync_dir(out.parent)
        _discard(old)
    except OSError as e:
        try:  # leave the newest complete checkpoint in place and no temporaries, where the disk lets us
            recover_checkpoint(out)
        except OSError:
            pass
        reason = e.strerror or str(e)
        raise CheckpointError(f"{out}: could not save the checkpoint ({reason}); the newest complete "
                              f"checkpoint before it is kept") from e
    return out


def checkpoint_files(d: str | os.PathLike) -> dict[str, bytes]:
    """The weights and checkpoint.json of checkpoint directory ``d`` as bytes (no training state):
    what :func:`save_checkpoint` stores of it as an attachment."""
    return {name: (Path(d) / name).read_bytes() for name in ("model.safetensors", META_FILE)}


def resolve_checkpoint_dir(path: str | os.PathLike) -> Path:
    """A checkpoint directory from a checkpoint dir, a run dir (its best, else last checkpoint) or
    the checkpoint.json inside one. A checkpoint whose save was interrupted resolves to the newest
    complete one of it and its temporaries (see the module docstring)."""
    p = Path(path)
    if p.is_file() and p.name == META_FILE:
        p = p.parent
    if p.is_file():
        kind = "a pickle-based torch checkpoint" if p.suffix in (".pt", ".pth", ".ckpt", ".pkl") else "a file"
        raise CheckpointError(f"{p}: is {kind}, not a spaformer checkpoint directory; pickled checkpoints "
                              f"are never loaded since unpickling can run arbitrary code")
    subs = ("checkpoints/best", "checkpoints/last", "best", "last") if p.is_dir() and not (p / META_FILE).exists() \
        else ("",)
    for sub in subs:  # a run directory: its best checkpoint, else its last (never a silent fall-back
        d = p / sub if sub else p  # from a broken best to the last: the first that exists is read)
        written = [c for c in (_sibling(d, TMP_SUFFIX), d, _sibling(d, OLD_SUFFIX)) if (c / META_FILE).is_file()]
        if written:
            return newest_complete(d) or (d if d in written else written[0])  # incomplete: the reader says why
    if not p.exists():
        raise CheckpointError(f"{p}: no such checkpoint or run directory")
    if not p.is_dir():  # a FIFO, a device, a plain file: say what it is
        raise CheckpointError(f"{p}: not a spaformer checkpoint or run directory (it {safety.what_is(p)})")
    if p.is_dir() and not os.access(p, os.R_OK | os.X_OK):
        raise CheckpointError(f"{p}: cannot be read (permission denied)")
    raise CheckpointError(f"{p}: not a spaformer checkpoint (no checkpoint.json) nor a run directory")


def read_checkpoint_meta(path: str | os.PathLike) -> tuple[Path, dict[str, Any]]:
    d = resolve_checkpoint_dir(path)
    try:
        meta = json.loads((d / "checkpoint.json").read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{d / 'checkpoint.json'}: not valid JSON ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{d}: not a {CHECKPOINT_FORMAT} (format {meta.get('format')!r})"
                              if isinstance(meta, dict) else f"{d}: checkpoint.json is not an object")
    version = meta.get("version")
    if not isinstance(version, int) or not 1 <= version <= CHECKPOINT_VERSION:
        raise CheckpointError(f"{d}: checkpoint format version {version!r}; this spaformer reads version "
                              f"{CHECKPOINT_VERSION}")
    model = meta.get("model")
    if not isinstance(model, dict) or not isinstance(model.get("name"), str) or not isinstance(
        model.get("config"), dict
    ):
        raise CheckpointError(f"{d}: checkpoint.json lacks the model name and config")
    exp = meta.get("experiment")
    data = exp.get("data") if isinstance(exp, dict) else None
    order = data.get("order") if isinstance(data, dict) else None
    if order is not None and order not in ORDER_PATTERNS:
        raise CheckpointError(f"{d / META_FILE}: experiment.data.order {order!r} is not an order pattern of this "
                              f"spaformer ({', '.join(ORDER_PATTERNS)})")
    return d, meta


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a checkpoint's metadata and weights (safetensors: no code can run)."""
    d, meta = read_checkpoint_meta(path)
    weights = d / "model.safetensors"
    if not weights.is_file():
        raise CheckpointError(f"{weights}: missing")
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{weights}: unreadable or truncated ({e})") from e
    for key, tensor in state.items():
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise CheckpointError(f"{weights}: tensor {key!r} holds NaN or infinite values (a diverged or damaged "
                                  f"checkpoint)")
    return Checkpoint(path=d, meta=meta, state_dict=state)


def load_training_state(path: str | os.PathLike) -> dict[str, Any]:
    """Optimizer, scheduler and RNG states of a checkpoint (``weights_only=True``: no code runs)."""
    d = resolve_checkpoint_dir(path)
    f = d / "training.pt"
    if not f.is_file():
        raise CheckpointError(f"{d}: has no training state (a weights-only checkpoint cannot be resumed)")
    try:
        return torch.load(f, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(f"{f}: refused training state: it holds Python objects other than tensors and "
                              f"plain containers, which could run code when unpickled, so it is never loaded") from e
    except Exception as e:  # noqa: BLE001 - any failure here means the file is not a safe state
        raise CheckpointError(f"{f}: refused or unreadable training state ({str(e).splitlines()[0]})") from e
