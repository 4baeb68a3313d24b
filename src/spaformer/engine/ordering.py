"""Which assembly order a pose model sees: the order modes of ``assemble`` and ``evaluate``.

A pose model such as SPAFormer is trained on one order pattern (``diagonal``, ...) computed from
the assembled ground truth. At test time the order comes from one of these modes:

- ``predicted``: the checkpoint's order predictor (:mod:`spaformer.models.order_predictor`), from
  the parts alone. It is stored next to the pose model as the sub-directory ``order_predictor/``
  of the checkpoint directory (an ordinary checkpoint: ``checkpoint.json`` + ``model.safetensors``),
  put there by :func:`attach_order_predictor`, and loaded by :func:`load_order_predictor`.
- ``input``: the parts in the order they were given (files on the command line; a dataset's
  stored part order).
- ``refine``: model-free: assemble once with an initial order (``predicted`` when the checkpoint
  has an order predictor, else ``input``), compute the training pattern from the *predicted*
  centroids, assemble again in that order, and repeat until the order stops changing (at most
  ``refine_steps`` re-assemblies).
- ``<pattern>`` (``diagonal``, ``top_to_bottom``, ...): the pattern from the ground truth (only
  where it is known: ``evaluate``, ``assemble --gt``).
- an explicit order: ``3,1,0,2`` (``assemble``) or a file of them (``--order-file``).

:class:`OrderedPredictor` wraps a plain pose predictor ``(AssemblyBatch) -> (T, 7)`` so that it
sees every shape in the chosen order and returns poses in the batch's own slots; the result then
does not depend on the order the batch came in, except through ``input`` (and ``refine`` without a
predictor, which starts from it).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from spaformer.data.batch import AssemblyBatch
from spaformer.data.orders import DEFAULT_ORDER, ORDER_PATTERNS, pattern_order
from spaformer.data.record import validate_order
from spaformer.data.reorder import input_order, reorder_batch, unpermute
from spaformer.engine.checkpoint import CheckpointError, load_checkpoint, read_checkpoint_meta
from spaformer.engine.weights import ORDER_PREDICTOR_DIR
from spaformer.geometry.rotation import apply_pose
from spaformer.scoring.order_metrics import OrderRecord, summarize_orders

ORDER_MODES = ("predicted", "input", "refine")
# Patterns that a predicted assembly can be re-ordered by (refine): those computed from the parts.
REFINABLE_PATTERNS = ("diagonal", "top_to_bottom", "bottom_to_top", "descending_size")
REFINE_STEPS = 3
ORDER_CHOICES = f"{' | '.join(ORDER_MODES)} | {' | '.join(p for p in ORDER_PATTERNS if p != 'random')}"


@dataclass(frozen=True)
class OrderSpec:
    """A parsed ``--order``: ``kind`` is a mode of :data:`ORDER_MODES`, ``"pattern"`` (the GT
    pattern ``pattern``) or ``"explicit"`` (``text`` holds the indices, parsed per shape)."""

    kind: str
    pattern: str | None = None
    text: str | None = None

    @property
    def needs_ground_truth(self) -> bool:
        return self.kind == "pattern"

    def label(self) -> str:
        if self.kind == "pattern":
            return str(self.pattern)
        return str(self.text) if self.kind == "explicit" else {"input": "input order"}.get(self.kind, self.kind)


def parse_order_spec(text: str, name: str = "--order") -> OrderSpec:
    """``predicted`` | ``input`` | ``refine`` | a pattern name | part indices ``3,1,0,2``."""
    t = text.strip()
    if t in ORDER_MODES:
        return OrderSpec(t)
    if t in ORDER_PATTERNS:
        return OrderSpec("pattern", pattern=t)
    if t and all(tok.lstrip("-").isdigit() for tok in t.replace(",", " ").split()):
        return OrderSpec("explicit", text=t)
    raise ValueError(f"{name}: {text.strip()[:80]!r} is neither an order mode ({ORDER_CHOICES}) nor part "
                     f"indices like 3,1,0,2")


def training_pattern(meta: Mapping[str, Any]) -> str:
    """The order pattern a checkpoint's model was trained with (its experiment's ``data.order``)."""
    exp = meta.get("experiment", {})
    data = exp.get("data", {}) if isinstance(exp, Mapping) else {}
    return str(data.get("order", DEFAULT_ORDER)) if isinstance(data, Mapping) else DEFAULT_ORDER


# -- the order predictor next to a pose checkpoint ------------------------------------------------
def order_predictor_dir(checkpoint_dir: str | os.PathLike) -> Path | None:
    """The ``order_predictor/`` of a checkpoint directory, or None when it has none."""
    d = Path(checkpoint_dir) / ORDER_PREDICTOR_DIR
    return d if (d / "checkpoint.json").is_file() else None


@dataclass
class LoadedOrderPredictor:
    """An order predictor in eval mode, the pattern it predicts, and where it came from."""

    model: torch.nn.Module
    pattern: str
    path: Path
    device: torch.device

    def orders(self, batch: AssemblyBatch) -> list[np.ndarray]:
        """Per shape, the predicted order of the batch's slots."""
        return self.model.predict_orders(batch.to(self.device))

    @torch.no_grad()
    def scores(self, batch: AssemblyBatch) -> list[np.ndarray]:
        """Per shape, the rank scores (P_b,) of the batch's slots (higher = earlier)."""
        self.model.eval()
        s = self.model(batch.to(self.device)).double().cpu().numpy()
        return [s[sl] for sl in batch.shape_slices]


def likely_orders(scores: np.ndarray, groups: np.ndarray, k: int, width: int | None = None) -> list[np.ndarray]:
    """Up to ``k`` orders of highest Plackett-Luce probability under ``scores`` (P,), distinct as
    sequences of ``groups`` (P,) (orders that only swap identical parts count once).

    Beam search of ``width`` (default 4k) partial orders; the first order returned is the most
    likely one, ``argsort(-scores)`` (ties by index).
    """
    s = np.asarray(scores, dtype=np.float64)
    p = len(s)
    width = width or 4 * k
    beams: list[tuple[float, list[int]]] = [(0.0, [])]
    for _ in range(p):
        grown = []
        for logp, prefix in beams:
            left = np.setdiff1d(np.arange(p), prefix)
            lse = float(np.logaddexp.reduce(s[left]))
            grown += [(logp + s[j] - lse, [*prefix, int(j)]) for j in left]
        grown.sort(key=lambda b: (-b[0], b[1]))
        beams, seen = [], set()
        for logp, prefix in grown:  # keep one of each group sequence
            key = tuple(np.asarray(groups)[prefix])
            if key not in seen:
                seen.add(key)
                beams.append((logp, prefix))
            if len(beams) == width:
                break
    return [np.asarray(prefix, dtype=np.int64) for _, prefix in beams[:k]]


def load_order_predictor(path: str | os.PathLike, device: torch.device | str = "cpu") -> LoadedOrderPredictor:
    """Load an order predictor checkpoint (CheckpointError when it holds another model)."""
    ck = load_checkpoint(path)
    if ck.model_name != "order_predictor":
        raise CheckpointError(f"{ck.path}: holds a {ck.model_name!r} model, not an order predictor")
    from spaformer.engine.trainer import resolve_device

    dev = resolve_device(device) if isinstance(device, str) else device
    model = ck.build_model().to(dev)
    model.eval()
    return LoadedOrderPredictor(model, training_pattern(ck.meta), ck.path, dev)


def attach_order_predictor(pose_checkpoint: str | os.PathLike, predictor_checkpoint: str | os.PathLike,
                           overwrite: bool = False) -> Path:
    """Copy a trained order predictor into ``<pose checkpoint dir>/order_predictor/`` (the shipped
    form of :func:`spaformer.engine.weights.export_checkpoint`: weights + descriptive metadata).

    Both may be checkpoint or run directories. Raises CheckpointError when the predictor is not an
    order predictor or predicts another pattern than the pose model was trained with.
    """
    from spaformer.engine.weights import export_checkpoint

    pose_dir, pose_meta = read_checkpoint_meta(pose_checkpoint)
    pred_dir, pred_meta = read_checkpoint_meta(predictor_checkpoint)
    if pred_meta["model"]["name"] != "order_predictor":
        raise CheckpointError(f"{pred_dir}: holds a {pred_meta['model']['name']!r} model, not an order predictor")
    if pose_meta["model"]["name"] == "order_predictor":
        raise CheckpointError(f"{pose_dir}: is an order predictor, not a pose model to attach one to")
    want, have = training_pattern(pose_meta), training_pattern(pred_meta)
    if want != have:
        raise CheckpointError(f"{pred_dir}: predicts {have!r} orders but the pose model {pose_dir} was trained "
                              f"on {want!r} orders")
    return export_checkpoint(pred_dir, pose_dir / ORDER_PREDICTOR_DIR, overwrite=overwrite,
                             note=f"order predictor of the {want} pattern (spaformer.engine.ordering)")


# -- orders of a batch ----------------------------------------------------------------------------
def predicted_centroids(batch: AssemblyBatch, poses: Tensor) -> Tensor:
    """Centroids (T, 3) of the parts posed by ``poses`` (T, 7) (normalised assembled frame)."""
    return apply_pose(poses.to(batch.points.device, torch.float64), batch.points.double()).mean(dim=1)


def pattern_orders(batch: AssemblyBatch, pattern: str, centroids: Tensor) -> list[np.ndarray]:
    """Per shape, ``pattern``'s order of the batch's slots from part centroids (T, 3)."""
    c = centroids.detach().cpu().numpy()
    pts = batch.points.detach().cpu().numpy()
    volumes = (pts.max(axis=1) - pts.min(axis=1)).astype(np.float64).prod(axis=1)
    return [pattern_order(pattern, c[sl], volumes[sl]) for sl in batch.shape_slices]


def _compose(first: Sequence[np.ndarray], then: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Orders of a batch reordered by ``first`` -> the same orders in the original slots."""
    return [np.asarray(f)[np.asarray(t)] for f, t in zip(first, then, strict=True)]


def predicted_orders(order_model: LoadedOrderPredictor, batch: AssemblyBatch) -> list[np.ndarray]:
    """Per shape, the order predictor's order of the batch's slots, predicted from the parts in
    source order (so that no tie is broken by a slot order that could carry the ground truth)."""
    first = input_order(batch)
    return _compose(first, order_model.orders(reorder_batch(batch, first)))


def with_predicted_orders(batch: AssemblyBatch, order_model: LoadedOrderPredictor, chosen: Sequence[bool]
                          ) -> AssemblyBatch:
    """The batch with every shape b where ``chosen[b]`` in the order predictor's order (the others
    keep their slots): what a pose model trained on predicted orders sees (``data.order_predictor``)."""
    if len(chosen) != batch.batch_size:
        raise ValueError(f"{len(chosen)} choices for a batch of {batch.batch_size} shapes")
    if not any(chosen):
        return batch
    keep = [np.arange(sl.stop - sl.start, dtype=np.int64) for sl in batch.shape_slices]
    pred = predicted_orders(order_model, batch)
    return reorder_batch(batch, [pred[b] if c else keep[b] for b, c in enumerate(chosen)])


def resolve_order_predictor(spec: str | os.PathLike, device: torch.device | str = "cpu") -> LoadedOrderPredictor:
    """An order predictor from an order-predictor checkpoint, or from a pose checkpoint (a
    directory, a run directory or the name of shipped weights) that has one attached."""
    from spaformer.engine.weights import resolve_weights

    d, meta = read_checkpoint_meta(resolve_weights(spec))
    if meta["model"]["name"] == "order_predictor":
        return load_order_predictor(d, device)
    attached = order_predictor_dir(d)
    if attached is None:
        raise CheckpointError(f"{spec}: a {meta['model']['name']!r} checkpoint with no {ORDER_PREDICTOR_DIR}/, "
                              f"and not an order predictor itself")
    return load_order_predictor(attached, device)


@dataclass
class OrderedPredictor:
    """A pose predictor that sees every shape in the order of ``spec`` (module docstring).

    predict: ``(AssemblyBatch) -> (T, 7)`` poses in the batch's slots; pattern: the pose model's
    training pattern (``refine`` recomputes it); order_model: the order predictor, or None;
    explicit: for ``explicit``/file orders, a function ``(shape index in batch, batch) -> order of
    source part indices``. After each call, ``last_orders`` holds the order used for every shape
    (of the batch's slots) and ``refine_rounds`` the re-assemblies of each shape (refine).
    ``records`` gathers, when ``score_against_slots``, each shape's :class:`OrderRecord` against
    the batch's slot order (which ``evaluate`` loads in the GT pattern).
    """

    predict: Callable[[AssemblyBatch], Tensor]
    spec: OrderSpec
    pattern: str = DEFAULT_ORDER
    order_model: LoadedOrderPredictor | None = None
    refine_steps: int = REFINE_STEPS
    explicit: Callable[[int, AssemblyBatch], np.ndarray] | None = None
    search: int = 1
    score_against_slots: bool = False
    last_orders: list[np.ndarray] = field(default_factory=list)
    refine_rounds: list[int] = field(default_factory=list)
    records: list[OrderRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.spec.kind == "predicted" and self.order_model is None:
            raise ValueError("--order predicted needs an order predictor, and this checkpoint has none "
                             f"(no {ORDER_PREDICTOR_DIR}/ next to it); use --order input, refine or a pattern")
        if self.spec.kind == "refine" and self.pattern not in REFINABLE_PATTERNS:
            raise ValueError(f"--order refine recomputes the training pattern from the predicted assembly; the "
                             f"pattern {self.pattern!r} cannot be (refinable: {', '.join(REFINABLE_PATTERNS)})")
        if self.spec.kind == "pattern" and self.spec.pattern not in REFINABLE_PATTERNS:
            raise ValueError(f"--order {self.spec.pattern}: not computable from a posed shape here (use one of "
                             f"{', '.join(REFINABLE_PATTERNS)})")
        if self.spec.kind == "explicit" and self.explicit is None:
            raise ValueError("an explicit order needs the function that gives each shape's order")
        if self.search < 1:
            raise ValueError(f"--order-search must be >= 1, got {self.search}")
        if self.search > 1 and (self.spec.kind != "predicted" or self.order_model is None):
            raise ValueError("--order-search searches the order predictor's likely orders: it needs --order "
                             "predicted and a checkpoint with an order predictor")
        if self.refine_steps < 1:
            raise ValueError(f"refine_steps must be >= 1, got {self.refine_steps}")

    def label(self) -> str:
        """The order mode in words: ``predicted``, ``predicted, best of 4``, ``refine``, ..."""
        return self.spec.label() + (f", best of {self.search}" if self.search > 1 else "")

    @property
    def __name__(self) -> str:  # the evaluator names predictors by it
        return f"{getattr(self.predict, '__name__', 'predictor')} (order {self.label()})"

    def initial_orders(self, batch: AssemblyBatch) -> list[np.ndarray]:
        """The orders before any refinement: predicted (from the input order, so no tie is broken by
        a slot order that could carry the ground truth), input, pattern or explicit."""
        kind = self.spec.kind
        if kind == "pattern":
            assert self.spec.pattern is not None
            return pattern_orders(batch, self.spec.pattern, predicted_centroids(batch, batch.poses))
        if kind == "explicit":
            assert self.explicit is not None
            slots = input_order(batch)  # source part index -> slot
            return [slots[b][self.explicit(b, batch)] for b in range(batch.batch_size)]
        first = input_order(batch)
        if kind == "input" or (kind == "refine" and self.order_model is None):
            return first
        assert self.order_model is not None
        return predicted_orders(self.order_model, batch)

    def _poses(self, batch: AssemblyBatch, orders: Sequence[np.ndarray]) -> Tensor:
        pred = self.predict(reorder_batch(batch, orders)).to("cpu", torch.float32)
        return unpermute(pred, orders, batch.part_offsets.cpu())

    def __call__(self, batch: AssemblyBatch) -> Tensor:
        batch = batch.to("cpu")
        orders = self.initial_orders(batch)
        poses = self._poses(batch, orders)
        if self.search > 1:
            orders, poses = self._search(batch, orders, poses)
        rounds = [0] * batch.batch_size
        if self.spec.kind == "refine":
            for _ in range(self.refine_steps):
                new = pattern_orders(batch, self.pattern, predicted_centroids(batch, poses))
                changed = [b for b in range(batch.batch_size) if not np.array_equal(new[b], orders[b])]
                if not changed:
                    break
                poses_new = self._poses(batch, new)
                for b in changed:  # a shape whose order is stable keeps its poses
                    rounds[b] += 1
                mask = torch.zeros(batch.num_parts, dtype=torch.bool)
                slices = batch.shape_slices
                for b in changed:
                    mask[slices[b]] = True
                poses = torch.where(mask[:, None], poses_new, poses)
                orders = [new[b] if b in changed else orders[b] for b in range(batch.batch_size)]
        self.last_orders, self.refine_rounds = orders, rounds
        if self.score_against_slots:
            groups = batch.input_geo_ids.numpy()
            for b, (order, sl) in enumerate(zip(orders, batch.shape_slices, strict=True)):
                self.records.append(OrderRecord.of(order, np.arange(len(order)), groups[sl], batch.categories[b]))
        return poses

    def _search(self, batch: AssemblyBatch, orders: list[np.ndarray], poses: Tensor
                ) -> tuple[list[np.ndarray], Tensor]:
        """Assemble with the ``search`` most likely orders; keep per shape the assembly of best
        :func:`~spaformer.scoring.consistency.assembly_consistency` (the first order wins ties)."""
        from spaformer.scoring.consistency import assembly_consistency

        assert self.order_model is not None
        first = input_order(batch)
        inputs = reorder_batch(batch, first)
        scores = self.order_model.scores(inputs)
        slices = batch.shape_slices
        groups = batch.input_geo_ids.numpy()
        per_shape = []
        for f, sc, sl in zip(first, scores, slices, strict=True):
            per_shape.append([f[o] for o in likely_orders(sc, groups[sl][f], self.search)])
        best = [assembly_consistency(batch.points[sl], poses[sl]).score for sl in slices]
        orders, poses = list(orders), poses.clone()
        for c in range(1, self.search):
            todo = [b for b in range(batch.batch_size) if len(per_shape[b]) > c]
            if not todo:
                break
            trial = [per_shape[b][c] if len(per_shape[b]) > c else orders[b] for b in range(batch.batch_size)]
            trial_poses = self._poses(batch, trial)
            for b in todo:
                sl = slices[b]
                score = assembly_consistency(batch.points[sl], trial_poses[sl]).score
                if score > best[b]:
                    best[b], orders[b] = score, trial[b]
                    poses[sl] = trial_poses[sl]
        return orders, poses

    def order_summary(self) -> dict[str, Any]:
        """:func:`summarize_orders` of the gathered records (empty dict when none)."""
        return summarize_orders(self.records) if self.records else {}


def read_order_file(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """An ``evaluate --order-file``: one ``SHAPE_ID 3,1,0,2`` line per shape (indices into the
    shape's stored parts; ``#`` starts a comment). Errors name the file and line."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: order file does not exist")
    out: dict[str, np.ndarray] = {}
    for n, line in enumerate(p.read_text().splitlines(), 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        sid, _, rest = text.partition(" ")
        try:
            out[sid] = np.asarray([int(t) for t in rest.replace(",", " ").split()], dtype=np.int64)
        except ValueError:
            raise ValueError(f"{p}:{n}: expected 'SHAPE_ID 3,1,0,2', got {text[:80]!r}") from None
    return out


def file_orders(orders: Mapping[str, np.ndarray], name: str) -> Callable[[int, AssemblyBatch], np.ndarray]:
    """The ``explicit`` function of :class:`OrderedPredictor` for orders read by :func:`read_order_file`."""

    def lookup(b: int, batch: AssemblyBatch) -> np.ndarray:
        sid = batch.shape_ids[b]
        if sid not in orders:
            raise ValueError(f"{name}: has no order for shape {sid!r}")
        n = int(batch.part_counts[b])
        return validate_order(orders[sid], n, f"{name}: order of shape {sid!r}")

    return lookup


def evaluation_order(
    predict: Callable[[AssemblyBatch], Tensor],
    order: str | None,
    order_file: str | os.PathLike | None,
    *,
    pattern: str,
    checkpoint: str | os.PathLike | None = None,
    device: torch.device | str = "cpu",
    search: int = 1,
) -> tuple[Callable[[AssemblyBatch], Tensor], str, OrderedPredictor | None]:
    """The predictor and dataset order pattern of ``evaluate --order MODE / --order-file FILE``.

    pattern: the model's training pattern (the default, and the target the order modes are scored
    against); checkpoint: its directory (where ``predicted`` finds ``order_predictor/``). Returns
    ``(predictor, dataset pattern, wrapper)``: for a GT pattern the predictor as it is and no
    wrapper; otherwise an :class:`OrderedPredictor` that gathers Kendall tau / exact match against
    the dataset pattern (= ``pattern``). search: ``--order-search K`` (with ``predicted``).
    """
    if search > 1 and (order_file is not None or order not in (None, "predicted")):
        raise ValueError("--order-search searches the order predictor's likely orders: use it with --order predicted")
    if search > 1:
        order = "predicted"
    if order_file is not None:
        spec = OrderSpec("explicit", text=str(order_file))
        ordered = OrderedPredictor(predict, spec, pattern, explicit=file_orders(read_order_file(order_file),
                                                                                 str(order_file)),
                                   score_against_slots=True)
        return ordered, pattern, ordered
    if order is None:
        return predict, pattern, None
    spec = parse_order_spec(order)
    if spec.kind == "pattern":
        assert spec.pattern is not None
        return predict, spec.pattern, None
    if spec.kind == "explicit":
        raise ValueError(f"--order {order}: one order of part indices cannot fit every shape of a dataset; "
                         f"use --order-file with a 'SHAPE_ID 3,1,0,2' line per shape")
    found = order_predictor_dir(checkpoint) if checkpoint is not None else None
    model = load_order_predictor(found, device) if found is not None else None
    if spec.kind == "predicted" and model is None:
        where = f"{checkpoint} has no {ORDER_PREDICTOR_DIR}/" if checkpoint is not None else "a trivial predictor"
        raise ValueError(f"--order predicted: {where} (attach one with spaformer.engine.ordering."
                         f"attach_order_predictor); use --order input, refine or a pattern")
    if model is not None and model.pattern != pattern:
        raise ValueError(f"{model.path}: predicts {model.pattern!r} orders but the model was trained on {pattern!r}")
    ordered = OrderedPredictor(predict, spec, pattern, model, search=search, score_against_slots=True)
    return ordered, pattern, ordered
