"""Shipped weights: small checkpoints committed inside the package (``spaformer/assets/weights/NAME``).

A shipped checkpoint is an ordinary checkpoint directory (``model.safetensors`` + ``checkpoint.json``,
no ``training.pt``), found through :mod:`importlib.resources`, so ``spaformer assemble quickstart ...``
and ``spaformer demo`` work right after install with no training. :func:`export_checkpoint` makes
one from a trained checkpoint: it copies the weights and keeps only the metadata that describes the
model (name, config, epoch, step, metrics, versions, the data's points per part and content hash), with no training
history and no machine-specific paths.

Everything here is generic over the folders of ``spaformer/assets/weights/``: a new shipped
checkpoint (e.g. ``general``) is a new folder, found by name everywhere a checkpoint is taken
(``assemble``, ``evaluate``, ``demo --weights``, ``spaformer.load``), listed by ``spaformer weights``
and :func:`list_pretrained`. This module imports no torch (``spaformer weights`` stays fast);
the checkpoint reader is imported where a checkpoint is read.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

WEIGHTS_DIR = "assets/weights"
ORDER_PREDICTOR_DIR = "order_predictor"  # a pose checkpoint's order predictor (spaformer.engine.ordering)
DEFAULT_WEIGHTS = "general"
# Metadata fields copied as they are; everything else is dropped (history, best, experiment paths).
MAX_LINEAGE = 32  # init_from records followed at most (a guard against a record that contains itself)
KEPT_FIELDS = ("format", "version", "model", "epoch", "step", "metrics", "versions", "init_from")
# Experiment-config entries that are machine-specific paths (dropped from the copied experiment).
PATH_FIELDS = {("data", "path"), ("train", "out_dir"), ("train", "resume"), ("train", "init_from"),
               ("data", "order_predictor")}


def _checkpoint_error(msg: str) -> Exception:
    from spaformer.engine.checkpoint import CheckpointError

    return CheckpointError(msg)


def _weights_root() -> Path:
    root = resources.files("spaformer").joinpath(WEIGHTS_DIR)
    if not isinstance(root, Path):  # a zipped install: no directory to hand to the loader
        raise _checkpoint_error(f"spaformer is installed as a zip archive; its shipped weights ({root}) "
                                f"cannot be read as a directory")
    return root


def shipped_names() -> list[str]:
    """Names of the shipped checkpoints (sorted), e.g. ``["quickstart"]``; [] when none is installed."""
    root = _weights_root()
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir() if (d / "checkpoint.json").is_file())


def shipped_checkpoint(name: str = DEFAULT_WEIGHTS) -> Path:
    """The directory of the shipped checkpoint ``name``; CheckpointError naming the choices if absent."""
    names = shipped_names()
    if name not in names:
        have = ", ".join(names) if names else "none: this install has no spaformer/assets/weights"
        raise _checkpoint_error(f"unknown shipped weights {name!r} (shipped: {have})")
    d = _weights_root() / name
    if not (d / "model.safetensors").is_file():
        raise _checkpoint_error(f"{d}: shipped weights {name!r} lack model.safetensors (a broken install)")
    return d


def resolve_weights(spec: str | os.PathLike) -> Path:
    """A checkpoint path as given when it exists, else the shipped checkpoint of that name.

    Raises CheckpointError naming both readings when it is neither.
    """
    p = Path(spec)
    if p.exists():
        return p
    names = shipped_names()
    if str(spec) in names:
        return shipped_checkpoint(str(spec))
    shipped = ", ".join(names) if names else "none installed"
    raise _checkpoint_error(f"{spec}: no such checkpoint or run directory, nor the name of shipped weights "
                            f"(shipped: {shipped})")


def shipped_label(path: str | os.PathLike) -> str | None:
    """``path`` relative to the shipped weights' folder when it lies inside it (``general``,
    ``general/order_predictor``), else None: how a checkpoint names shipped weights it came from."""
    try:
        rel = Path(path).resolve().relative_to(_weights_root().resolve())
    except (OSError, ValueError):
        return None
    return rel.as_posix() if rel.parts else None


def shipped_name(path: str | os.PathLike) -> str | None:
    """The name of the shipped checkpoint that ``path`` is (or lies in), else None.

    Callers use it to keep outputs out of the installed package (e.g. evaluate's report directory).
    """
    try:
        root = _weights_root().resolve()
        p = Path(path).resolve()
    except (OSError, ValueError):
        return None
    if p.is_file():
        p = p.parent
    if p.parent == root and (p / "checkpoint.json").is_file():
        return p.name
    return None


@dataclass(frozen=True)
class ModelCard:
    """What a shipped checkpoint is: its model, training data, updates and recorded metrics.

    Read from its ``checkpoint.json`` only (no weights are loaded). ``metrics`` are the numbers the
    checkpoint records (for the quickstart weights: its validation split after the last epoch, see
    ``note``); ``data`` describes the training data (generator, its config, shape count, points per
    part) as far as it was recorded.
    """

    name: str
    path: Path
    model: str
    model_config: dict[str, Any]
    epoch: int | None
    updates: int | None
    data: dict[str, Any]
    metrics: dict[str, float]
    note: str | None
    versions: dict[str, str]
    init_from: dict[str, Any] | None = None  # trained on from other weights: their name and updates
    order_predictor: dict[str, Any] | None = None  # its order_predictor/: pattern, updates, metrics

    def summary(self) -> str:
        """A few lines for ``spaformer weights``: name, model, data, updates, metrics, note."""
        cfg = self.model_config
        size = ", ".join(f"{k} {cfg[k]}" for k in ("generator", "d_model", "num_layers", "max_parts") if k in cfg)
        for key, paper in (("feedback_passes", 0), ("hypotheses", 1)):  # named where not the paper's
            if (cfg.get(key) or paper) > paper:
                size += f", {key} {cfg[key]}"
        data = self.data
        synth = data.get("synth_config") or {}
        parts = []
        if data.get("generator"):
            parts.append(str(data["generator"]) + (f" preset {synth['name']!r}" if synth.get("name") else "")
                         + (f" seed {synth['seed']}" if "seed" in synth else ""))
        if data.get("mix"):
            parts.append("mix of " + " + ".join(str(d.get("name")) for d in data["mix"]))
        if "num_shapes" in data:
            parts.append(f"{data['num_shapes']} shapes" + (" in the first" if data.get("mix") else ""))
        if synth.get("categories"):
            parts.append(f"{len(synth['categories'])} categories")
        if "points_per_part" in data:
            parts.append(f"{data['points_per_part']} points per part")
        metrics = "  ".join(f"{k} {v:.2f}" for k, v in sorted(self.metrics.items()))
        lines = [f"{self.name}: {self.model} ({size})",
                 f"  data:    {', '.join(parts) or 'not recorded'}",
                 f"  updates: {self.updates if self.updates is not None else '?'} "
                 f"(epoch {self.epoch if self.epoch is not None else '?'})"
                 + (", after " + init_lineage(self.init_from, "updates of") if self.init_from else ""),
                 f"  metrics: {metrics or 'none recorded'}"]
        if self.order_predictor:
            op = self.order_predictor
            done = op.get("init_from") or {}
            scores = op.get("metrics") or {}
            lines.append(f"  order:   order predictor ({op.get('pattern', '?')}), {op.get('updates', '?')} updates"
                         + (" after " + init_lineage(done) if done else "")
                         + (f"; validation Kendall tau {scores['kendall_tau']:.3f}, exact match "
                            f"{scores['exact_match']:.1f} %" if {"kendall_tau", "exact_match"} <= set(scores) else ""))
        if self.note:
            lines.append(f"  note:    {self.note}")
        lines.append(f"  path:    {self.path}")
        return "\n".join(lines)


def model_card(name: str) -> ModelCard:
    """The :class:`ModelCard` of the shipped checkpoint ``name`` (CheckpointError if unknown or unreadable)."""
    d = shipped_checkpoint(name)
    try:
        meta = json.loads((d / "checkpoint.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _checkpoint_error(f"{d / 'checkpoint.json'}: unreadable ({e})") from e
    model = meta.get("model") if isinstance(meta.get("model"), dict) else {}
    return ModelCard(order_predictor=_order_predictor_card(d / ORDER_PREDICTOR_DIR),
                     name=name, path=d, model=str(model.get("name", "?")), model_config=dict(model.get("config", {})),
                     epoch=meta.get("epoch"), updates=meta.get("step"), data=dict(meta.get("data") or {}),
                     metrics=_recorded_metrics(meta), note=meta.get("note"),
                     versions=dict(meta.get("versions") or {}), init_from=init_from_record(meta))


def _recorded_metrics(meta: dict[str, Any]) -> dict[str, float]:
    """The numeric entries of a checkpoint.json's ``metrics``."""
    return {k: float(v) for k, v in (meta.get("metrics") or {}).items() if isinstance(v, (int, float))}


def init_from_record(meta: dict[str, Any]) -> dict[str, Any] | None:
    """A checkpoint.json's ``init_from`` record (the weights it was trained on from), or None."""
    return meta.get("init_from") if isinstance(meta.get("init_from"), dict) else None


def lineage_records(record: Any) -> Iterator[dict[str, Any]]:
    """``record`` (an ``init_from`` record, or a checkpoint.json), then the ``init_from`` it nests,
    and so on: at most :data:`MAX_LINEAGE` (a record that contains itself is cut off). A record's
    ``init_from`` is read when the next one is asked for, so a caller may complete it on the way."""
    seen = 0
    while isinstance(record, dict) and seen < MAX_LINEAGE:
        yield record
        record, seen = record.get("init_from"), seen + 1


def _meta_at(path: Path) -> dict[str, Any] | None:
    """The checkpoint.json at ``path`` (a checkpoint directory or the file), or None when there is
    none or it cannot be read."""
    from spaformer.engine.checkpoint import CheckpointError, read_checkpoint_meta

    try:
        return read_checkpoint_meta(path)[1] if path.exists() else None
    except CheckpointError:
        return None


def init_lineage(record: dict[str, Any], unit: str = "of") -> str:
    """The weights a checkpoint was trained on from, and theirs in turn, in words: ``2000 updates of
    runs/order-ft, after 1000 of general/order_predictor`` (``record``: an ``init_from`` record, the
    one it came from nested as its own ``init_from``)."""
    return ", after ".join(f"{r.get('step', '?')} {unit if k == 0 else 'of'} {r.get('checkpoint', '?')}"
                           for k, r in enumerate(lineage_records(record)))


def with_lineage(meta: dict[str, Any]) -> dict[str, Any]:
    """``meta`` with its ``init_from`` chain completed where it ends in a checkpoint directory that
    still exists and has the recorded updates (a run trained before the trainer nested the records:
    that directory's own ``init_from`` is added), and paths into the shipped weights named as
    :func:`shipped_label` names them. Shipped weights are not followed (the weights of a name change
    when new ones are shipped). Returns a new dict; ``meta`` is not changed."""
    out = json.loads(json.dumps(meta))
    for record in lineage_records(out.get("init_from")):
        label = shipped_label(str(record.get("checkpoint", "")))
        if label is not None:  # a path into the shipped weights is named as they are
            record["checkpoint"] = label
        elif record.get("init_from") is None:
            parent = _meta_at(Path(str(record.get("checkpoint", "")))) or {}
            if parent.get("step") == record.get("step") and init_from_record(parent) is not None:
                record["init_from"] = init_from_record(parent)
    return out


def _order_predictor_card(d: Path) -> dict[str, Any] | None:
    """What ``d/checkpoint.json`` says of an attached order predictor, or None when there is none."""
    try:
        meta = json.loads((d / "checkpoint.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    exp = meta.get("experiment") if isinstance(meta.get("experiment"), dict) else {}
    data = exp.get("data") if isinstance(exp.get("data"), dict) else {}
    return {"pattern": data.get("order", "diagonal"), "updates": meta.get("step"),
            "metrics": _recorded_metrics(meta), "init_from": init_from_record(meta)}


def list_pretrained() -> list[ModelCard]:
    """The model cards of every shipped checkpoint, sorted by name (``spaformer.list_pretrained()``)."""
    return [model_card(n) for n in shipped_names()]


def shipped_meta(meta: dict[str, Any], note: str | None = None) -> dict[str, Any]:
    """The metadata of a shipped checkpoint made from a trained one's ``meta`` (see module docstring)."""
    out = {k: meta[k] for k in KEPT_FIELDS if k in meta}
    data = meta.get("data", {})
    n = data.get("points_per_part")
    if not isinstance(n, int) or n < 1:
        raise _checkpoint_error("the checkpoint does not record its data's points_per_part; a shipped "
                                "checkpoint must (spaformer assemble reads it)")
    out["data"] = {"points_per_part": n}
    # inputs: how the model reads its parts (evaluate, assemble); hash: the (first) training set's
    # content hash, which a run started from these weights records in its init_from
    for key in ("num_shapes", "inputs", "hash"):
        if key in data:
            out["data"][key] = data[key]
    if data.get("mix"):  # a training mix: every dataset by folder name and content hash, no paths
        out["data"]["mix"] = [{"name": Path(str(d.get("path", "?"))).name, "hash": d.get("hash")}
                              for d in [data, *data["mix"]] if isinstance(d, dict)]
    source = data.get("meta_source", {})
    if isinstance(source, dict) and "config" in source:
        out["data"]["generator"] = source.get("generator")
        out["data"]["synth_config"] = source["config"]
    exp = meta.get("experiment")
    if isinstance(exp, dict):
        out["experiment"] = {
            sec: ({k: v for k, v in val.items() if (sec, k) not in PATH_FIELDS} if isinstance(val, dict) else val)
            for sec, val in exp.items()
        }
    if note:
        out["note"] = note
    return out


def _name_replaced_weights(meta: dict[str, Any], dst: Path) -> dict[str, Any]:
    """``meta`` with every record of its ``init_from`` chain that names the weights at ``dst`` (which
    these replace, e.g. ``general`` trained on and shipped again as ``general``) named ``<name> (as
    shipped before these)``: after the export the name means the new weights, so the chain must not
    point at them. The record with the replaced weights' update count is completed with their own
    ``init_from``. Returns a new dict; ``meta`` is not changed."""
    replaced = _meta_at(dst / "checkpoint.json")
    if replaced is None:
        return meta
    names = {str(dst), dst.resolve().as_posix(), shipped_label(dst)} - {None}
    out = json.loads(json.dumps(meta))
    for record in lineage_records(out.get("init_from")):
        if str(record.get("checkpoint")) in names:
            record["checkpoint"] = f"{shipped_label(dst) or dst} (as shipped before these)"
            if (record.get("init_from") is None and replaced.get("step") == record.get("step")
                    and init_from_record(replaced) is not None):
                record["init_from"] = init_from_record(replaced)
    return out


def export_checkpoint(src: str | os.PathLike, dst: str | os.PathLike, note: str | None = None,
                      overwrite: bool = False) -> Path:
    """Copy a trained checkpoint's weights and its :func:`shipped_meta` into ``dst`` (a new directory)."""
    from spaformer.engine.checkpoint import read_checkpoint_meta

    d, meta = read_checkpoint_meta(src)
    meta = with_lineage(meta)
    out = Path(dst)
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out}: already exists")
    meta = _name_replaced_weights(meta, out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(d / "model.safetensors", out / "model.safetensors")
    (out / "checkpoint.json").write_text(json.dumps(shipped_meta(meta, note), indent=1, sort_keys=True) + "\n")
    return out


__all__ = ["DEFAULT_WEIGHTS", "ModelCard", "export_checkpoint", "init_from_record", "init_lineage", "lineage_records",
           "list_pretrained", "model_card", "resolve_weights", "shipped_checkpoint", "shipped_label", "shipped_meta",
           "shipped_name", "shipped_names", "with_lineage"]
