"""Trained models as predictors: a checkpoint -> ``(AssemblyBatch) -> (T, 7)`` poses."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from spaformer.data.inputs import InputConfig
from spaformer.engine.checkpoint import CheckpointError, load_checkpoint
from spaformer.engine.trainer import make_predictor, resolve_device
from spaformer.engine.weights import resolve_weights, shipped_name

if TYPE_CHECKING:
    from spaformer.engine.ordering import OrderedPredictor


def checkpoint_inputs(meta: dict[str, Any], path: str | os.PathLike = "checkpoint") -> InputConfig:
    """How the model of a checkpoint reads its parts at evaluation (:mod:`spaformer.data.inputs`):
    ``meta["data"]["inputs"]`` as the trainer records it; a checkpoint from before it was
    recorded read every stored point. Raises CheckpointError naming ``path`` for a bad record."""
    raw = meta.get("data", {}).get("inputs")
    if raw is None:
        return InputConfig()
    try:
        return InputConfig(**raw).for_evaluation()
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: data.inputs is not a valid input config ({e})") from None


def checkpoint_predictor(path: str | os.PathLike, device: str = "auto") -> tuple[Callable, dict[str, Any]]:
    """Load a checkpoint (dir, run dir, its checkpoint.json, or the name of shipped weights) as a predictor.

    Returns ``(predict, info)``; ``info`` has ``inputs`` (the :class:`InputConfig` fields of how
    the model reads its parts),  the checkpoint path, model name, epoch, the data
    path of its experiment (the default dataset to evaluate on) and ``shipped``: the name of the
    shipped weights it is, else None (their run directory is inside the installed package).
    """
    ck = load_checkpoint(resolve_weights(path))
    dev = resolve_device(device)
    model = ck.build_model().to(dev)
    model.eval()
    experiment = ck.meta.get("experiment", {})
    info = {
        "checkpoint": str(ck.path),
        "model": ck.model_name,
        "epoch": ck.meta.get("epoch"),
        "data_path": experiment.get("data", {}).get("path"),
        "order": experiment.get("data", {}).get("order", "diagonal"),
        "max_parts": ck.model_config.get("max_parts"),
        "run_dir": str(ck.path.parent.parent) if ck.path.parent.name == "checkpoints" else str(ck.path),
        "shipped": shipped_name(ck.path),
        "inputs": dataclasses.asdict(checkpoint_inputs(ck.meta, ck.path)),  # InputConfig(**info["inputs"])
    }
    return make_predictor(model, dev), info


@dataclasses.dataclass(frozen=True)
class EvaluationSetup:
    """What ``spaformer evaluate CHECKPOINT DATASET --order MODE`` scores with: the predictor (wrapped
    to assemble in the mode's order), the dataset order pattern the batches come in, how the model
    reads its parts, :func:`checkpoint_predictor`'s ``info``, and the order wrapper that gathers
    Kendall tau / exact match (None in a ground-truth pattern; it is ``predict`` otherwise)."""

    predict: Callable
    order: str
    inputs: InputConfig
    info: dict[str, Any]
    ordered: OrderedPredictor | None = None


def checkpoint_evaluation(path: str | os.PathLike, order: str | None = None, device: str = "cpu",
                          search: int = 1, order_file: str | os.PathLike | None = None) -> EvaluationSetup:
    """A checkpoint as ``spaformer evaluate`` uses it with ``--order MODE`` (None: the model's
    training pattern from the ground truth), ``--order-search K`` and ``--order-file FILE``; the
    CLI and the scripts that score it their own way share it."""
    from spaformer.data.orders import DEFAULT_ORDER
    from spaformer.engine.ordering import evaluation_order

    predict, info = checkpoint_predictor(path, device)
    predict, dataset_order, ordered = evaluation_order(predict, order, order_file,
                                                       pattern=info.get("order") or DEFAULT_ORDER,
                                                       checkpoint=info.get("checkpoint"), device=device,
                                                       search=search)
    return EvaluationSetup(predict, dataset_order, InputConfig(**info["inputs"]), info, ordered)
