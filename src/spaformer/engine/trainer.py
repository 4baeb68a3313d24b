"""The training loop: matching + losses, step decay, whole-split validation, exact resume.

A run directory holds everything of one experiment::

    config.yaml            the resolved experiment config
    checkpoints/last/      written every ``train.checkpoint_every`` epochs (atomic)
    checkpoints/best/      the epoch with the best validation PA (whole val split)
    checkpoints/step-N/    with ``train.snapshot_every``: the weights after N updates, kept for good
    checkpoints/*/order_predictor/   with ``data.order_predictor``: the order predictor trained with
    metrics.csv            one row per epoch (train losses, lr, validation metrics)
    tensorboard/           the same as TensorBoard scalars
    curves.png             training curves

Determinism: every epoch's shuffle depends only on (seed, epoch) and the RNG states are saved in the
checkpoint, so a run killed at any moment and resumed with ``--resume`` replays the interrupted
epoch from its start and ends with the same weights as an uninterrupted run (on CPU).

A run may start from other weights (``train.init_from``: fine-tuning, a longer run of shipped
weights) and may see a share of its training shapes in an order predictor's order instead of the
ground truth's (``data.order_predictor``), the orders it meets at test time.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import torch
import yaml
from torch import nn
from torch.utils.data import DataLoader, Subset

from spaformer.data.loader import AssemblyDataset, collate
from spaformer.data.mixture import DatasetMixture
from spaformer.data.store import AssemblyStore, open_dataset
from spaformer.engine import checkpoint as ckpt
from spaformer.engine.config import ExperimentConfig
from spaformer.engine.distributed import (
    DistributedContext,
    epoch_permutation,
    init_distributed,
    shutdown_distributed,
)
from spaformer.engine.divergence import DivergenceError, DivergenceGuard, TrainingError  # noqa: F401 (re-exported)
from spaformer.engine.ordering import (
    ORDER_PREDICTOR_DIR,
    LoadedOrderPredictor,
    resolve_order_predictor,
    with_predicted_orders,
)
from spaformer.engine.rundir import prepare_run_dir
from spaformer.engine.speed import adam_options, configure_step
from spaformer.models.growth import deepened_state
from spaformer.models.pose_feedback import with_feedback_passes
from spaformer.models.pose_hypotheses import with_hypotheses
from spaformer.models.registry import build_model
from spaformer.safety import DirLock
from spaformer.scoring.losses import LossWeights, assembly_loss, hypothesis_loss


class RunExistsError(FileExistsError):
    """The run directory already has checkpoints and neither resume nor overwrite was asked for."""


@dataclass
class TrainResult:
    run_dir: Path
    best_checkpoint: Path | None
    last_checkpoint: Path
    best_epoch: int | None
    best_metrics: dict[str, Any] | None
    history: list[dict[str, Any]]


def snapshot_name(step: int) -> str:
    """Directory name of the snapshot after ``step`` optimizer updates (sorts by updates)."""
    return f"step-{step:07d}"


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} was asked for but CUDA is not available")
    return torch.device(name)


def unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def make_predictor(model: nn.Module, device: torch.device) -> Callable:
    """A plain ``(AssemblyBatch) -> (T, 7)`` predictor of a model, in eval mode, on ``device``."""
    net = unwrap(model)

    def predict(batch):
        net.eval()
        with torch.no_grad():
            return net.predict(batch.to(device)).float().cpu()

    return predict


def _rng_state() -> dict[str, Any]:
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_history_csv(path: Path, history: list[dict[str, Any]]) -> None:
    lead = ["epoch", "step", "lr"]
    keys = lead + sorted({k for row in history for k in row} - set(lead))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(history)
    _write_text_atomic(path, buf.getvalue())


def plot_curves(path: Path, history: list[dict[str, Any]]) -> None:
    """Training losses and validation PA/CA/SR against optimizer updates as a PNG (with a training
    mix, also each dataset's validation PA, dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in history]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for key in ("train_total", "train_translation", "train_rotation", "train_shape"):
        vals = [r.get(key) for r in history]
        if any(v is not None for v in vals):
            axes[0].plot(steps, vals, label=key.removeprefix("train_"))
    axes[0].set_yscale("log")
    axes[0].set_xlabel("optimizer updates")
    axes[0].set_title("training loss")
    axes[0].legend(fontsize=8)
    per_dataset = sorted({k for r in history for k in r if k.startswith("val_PA@")})
    for key in ("val_PA", "val_CA", "val_SR", *per_dataset):
        pts = [(r["step"], r[key]) for r in history if r.get(key) is not None]
        if pts:
            style = "--" if "@" in key else "-"
            axes[1].plot(*zip(*pts, strict=True), style, marker="o", ms=3, label=key.removeprefix("val_"))
    axes[1].set_xlabel("optimizer updates")
    axes[1].set_ylabel("%")
    axes[1].set_title("validation (whole splits)")
    if axes[1].lines:
        axes[1].legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def initial_weights(spec: str, model_name: str, model_config: Any, grow_layers: bool = False,
                    grow_feedback: bool = False, grow_hypotheses: bool = False,
                    ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """The weights of ``train.init_from`` (a checkpoint, run directory or shipped name) for a run
    whose model is ``model_name`` with ``model_config``, and where they came from (``checkpoint``:
    the shipped name or the directory given, ``step``: the updates they had, ``data``: their
    training data's content hash, ``num_layers``: theirs when the run has more (``grow_layers``),
    ``feedback_passes``: theirs when the run has more (``grow_feedback``), ``hypotheses``: theirs
    when the run has more (``grow_hypotheses``), and ``init_from``: their
    own record when they were trained on from other weights in turn).

    The checkpoint's model config is read with the defaults of today's config class (a config
    entry added since it was saved has its default). Raises CheckpointError when the checkpoint's
    model or any of its config entries differs (but those the config class lists as
    ``training_only``, which change no weight); with ``grow_layers`` the checkpoint may have fewer
    ``num_layers`` (the run's model adds layers that start as identities:
    :func:`spaformer.models.growth.deepened_state`), with ``grow_feedback`` fewer
    ``feedback_passes`` (new passes start as copies that change nothing:
    :func:`spaformer.models.pose_feedback.with_feedback_passes`), with ``grow_hypotheses`` fewer
    ``hypotheses`` (new pose heads start as copies the model does not choose yet:
    :func:`spaformer.models.pose_hypotheses.with_hypotheses`), never more.
    """
    from spaformer.engine.weights import init_from_record, resolve_weights, shipped_label
    from spaformer.models.registry import make_model_config

    loaded = ckpt.load_checkpoint(resolve_weights(spec))
    want = json.loads(json.dumps(ckpt.model_meta(model_name, model_config)))
    have = {"name": loaded.model_name, "config": loaded.model_config}
    if have["name"] != want["name"]:
        raise ckpt.CheckpointError(f"train.init_from {spec}: a {have['name']!r} checkpoint, but this run trains "
                                   f"{want['name']!r}")
    have["config"] = json.loads(json.dumps(ckpt.model_meta(have["name"], make_model_config(have["name"],
                                                                                           have["config"]))))["config"]
    keys = sorted(set(want["config"]) | set(have["config"]))
    allowed = {"grow_layers": grow_layers, "grow_feedback": grow_feedback, "grow_hypotheses": grow_hypotheses}
    fewer = [key for key, _, _ in _GROWABLE if _fewer(have["config"], want["config"], key)]
    grown = [key for key, option, _ in _GROWABLE if key in fewer and allowed[option]]
    free = set(getattr(model_config, "training_only", ()))  # change no weight
    differ = [f"{k}: {have['config'].get(k)!r} there, {want['config'].get(k)!r} here" for k in keys
              if have["config"].get(k) != want["config"].get(k) and k not in free and k not in grown]
    if differ:
        on = [(key, option) for key, option, _ in _GROWABLE if allowed[option]]
        if on:
            hint = (f" ({' and '.join(f'train.{option}' for _, option in on)} {'lets' if len(on) == 1 else 'let'} "
                    f"the checkpoint have {' and '.join(f'fewer {key}' for key, _ in on)}, nothing else)")
        else:
            hint = next((f" (train.{option}=true {does})" for key, option, does in _GROWABLE if key in fewer), "")
        raise ckpt.CheckpointError(f"train.init_from {spec}: its model config differs from this run's ("
                                   + "; ".join(differ) + ")" + hint)
    if "num_layers" in grown and want["config"].get("norm_first") is False:
        raise ckpt.CheckpointError(f"train.init_from {spec}: train.grow_layers needs a pre-norm model "
                                   f"(model.norm_first: true): post-norm layers cannot start as identities")
    source = {"checkpoint": shipped_label(loaded.path) or str(spec), "step": loaded.meta.get("step"),
              "data": (loaded.meta.get("data") or {}).get("hash")}
    source |= {key: have["config"][key] for key in grown}
    if init_from_record(loaded.meta) is not None:  # they were trained on from others in turn
        source["init_from"] = init_from_record(loaded.meta)
    return loaded.state_dict, source


def grown_parameter_names(model: nn.Module, init_source: dict[str, Any] | None) -> set[str]:
    """Names of ``model``'s parameters that start from nothing learned, by its ``init_from``
    record: encoder layers past its ``num_layers`` (``train.grow_layers``) and the feedback
    embeddings of passes past its ``feedback_passes`` (``train.grow_feedback``; a new pass's
    encoder and head are copies of trained ones) and the extra pose heads and the confidence head
    of a model grown from one with fewer ``hypotheses`` (``train.grow_hypotheses``: the heads are
    copies of the trained one, but have to move away from it to answer otherwise).
    Empty without such a record."""
    from spaformer.models.transformer import TransformerEncoder

    if not init_source:
        return set()
    prefixes: list[str] = []
    if "num_layers" in init_source:
        for path, module in model.named_modules():
            if isinstance(module, TransformerEncoder):
                prefixes += [f"{path}.layers.{i}." for i in range(int(init_source["num_layers"]), len(module.layers))]
    if "feedback_passes" in init_source:
        passes = len(getattr(model, "feedback", ()))
        prefixes += [f"feedback.{i}.embed." for i in range(int(init_source["feedback_passes"]), passes)]
    if "hypotheses" in init_source:  # the confidence head, and the copied heads that must move to new answers
        prefixes.append("hypotheses.")
    return {name for name, _ in model.named_parameters() if name.startswith(tuple(prefixes))} if prefixes else set()


def parameter_groups(model: nn.Module, lr: float, grown_lr_factor: float,
                     init_source: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The optimizer's parameter groups: one at ``lr``, and when ``grown_lr_factor`` is not 1 and
    the run grew the model (:func:`grown_parameter_names`), the fresh parameters at ``lr *
    grown_lr_factor`` in a second group (the step decay scales both)."""
    grown = grown_parameter_names(model, init_source) if grown_lr_factor != 1 else set()
    named = list(model.named_parameters())
    groups = [{"params": [p for n, p in named if n not in grown], "lr": lr}]
    if grown:
        groups.append({"params": [p for n, p in named if n in grown], "lr": lr * grown_lr_factor})
    return groups


# The model config entries that train.init_from may have fewer of when the run's grow option is on:
# (entry, option, what the option then does).
_GROWABLE = (("num_layers", "grow_layers", "adds the missing layers as identities"),
             ("feedback_passes", "grow_feedback", "adds the missing feedback passes as copies that change nothing"),
             ("hypotheses", "grow_hypotheses", "adds the missing pose heads as copies not chosen yet"))


def _fewer(have: dict[str, Any], want: dict[str, Any], key: str) -> bool:
    """Whether a checkpoint's model config ``have`` has a smaller integer ``key`` than ``want``."""
    a, b = have.get(key), want.get(key)
    return isinstance(a, int) and isinstance(b, int) and a < b


def _subset(ds: AssemblyDataset, limit: int | None) -> torch.utils.data.Dataset:
    return Subset(ds, range(min(limit, len(ds)))) if limit is not None else ds


class Trainer:
    """Trains one experiment into a run directory. See the module docstring."""

    def __init__(
        self,
        config: ExperimentConfig,
        run_dir: str | os.PathLike | None = None,
        resume: bool = False,
        overwrite: bool = False,
        log: Callable[[str], None] | None = None,
    ):
        self.cfg = config
        self.run_dir = Path(run_dir or config.train.out_dir)
        self.resume, self.overwrite = resume, overwrite
        self.log = log or partial(print, flush=True)
        self._lock: DirLock | None = None  # the run directory's, held while training

    # -- set-up -------------------------------------------------------------------------------
    def _prepare_run_dir(self, ctx: DistributedContext, store: AssemblyStore) -> None:
        """Check, lock and (re)start or recover the run directory: :mod:`spaformer.engine.rundir`."""
        ctx.barrier()  # every process has looked before the main one creates anything
        if ctx.is_main:
            self._lock = prepare_run_dir(self.run_dir, self.cfg, resume=self.resume, overwrite=self.overwrite,
                                         data_hash=store.content_hash)
            (self.run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
            _write_text_atomic(self.run_dir / "config.yaml", yaml.safe_dump(self.cfg.to_dict(), sort_keys=False))
        ctx.barrier()

    def _datasets(self, stores: list[AssemblyStore]):
        """The training set (one dataset, or a :class:`DatasetMixture` of every store's training
        split) and the validation datasets (one per store)."""
        d, seed = self.cfg.data, self.cfg.train.seed
        trains, vals = [], []
        for store in stores:
            train = AssemblyDataset(store, d.train_split, d.order, seed, d.categories, inputs=d.input_config(),
                                    merge=d.merge_config(), keep_stored_points=False)
            if len(train) == 0:
                raise ValueError(f"{store.root}: split {d.train_split!r} has no shapes to train on")
            trains.append(train)
            vals.append(AssemblyDataset(store, d.val_split, d.order, seed, d.categories))
        if len(stores) == 1 and d.epoch_shapes is None:
            return _subset(trains[0], d.max_train_shapes), vals
        if d.max_train_shapes is not None:
            raise ValueError("data.max_train_shapes applies to one dataset; with data.mix or data.epoch_shapes "
                             "set the epoch's size with data.epoch_shapes")
        return DatasetMixture(trains, d.mix_weights), vals

    def _epoch_order(self, train_ds, epoch: int, ctx: DistributedContext) -> list[int]:
        """This process's shapes of ``epoch``, in order (the same for a resumed run)."""
        d, seed = self.cfg.data, self.cfg.train.seed
        if not isinstance(train_ds, DatasetMixture):
            return epoch_permutation(len(train_ds), seed, epoch, ctx)
        shapes = train_ds.epoch_indices(seed, epoch, d.epoch_shapes or len(train_ds))
        return [int(shapes[i]) for i in epoch_permutation(len(shapes), seed, epoch, ctx)]

    # -- the loop -----------------------------------------------------------------------------
    def fit(self) -> TrainResult:
        cfg = self.cfg
        device = resolve_device(cfg.train.device)
        if cfg.train.threads:
            torch.set_num_threads(cfg.train.threads)
        ctx = init_distributed(device.type)
        if ctx.enabled and device.type == "cuda":
            device = torch.device("cuda", ctx.local_rank)
        try:
            return self._fit(device, ctx)
        finally:
            if self._lock is not None:
                self._lock.release()
                self._lock = None
            shutdown_distributed(ctx)

    def _fit(self, device: torch.device, ctx: DistributedContext) -> TrainResult:
        cfg = self.cfg
        # Bad datasets fail before the run directory is made.
        stores = [open_dataset(path) for path in cfg.data.dataset_paths()]
        store = stores[0]
        train_ds, val_sets = self._datasets(stores)
        model_cfg = cfg.model_config()
        # Bad starting weights fail before the run directory is made too.
        init_weights, init_source = (initial_weights(cfg.train.init_from, cfg.model_name(), model_cfg,
                                                     cfg.train.grow_layers, cfg.train.grow_feedback,
                                                     cfg.train.grow_hypotheses)
                                     if cfg.train.init_from and not self.resume else (None, None))
        order_model = self._order_model(log=ctx.is_main)
        self._prepare_run_dir(ctx, store)
        torch.manual_seed(cfg.train.seed)
        model = build_model(cfg.model_name(), model_cfg).to(device)
        if init_weights is not None:
            growth: list[str] = []  # what the grow options added, for the log
            if "num_layers" in init_source:
                init_weights, deepened = deepened_state(init_weights, model)
                growth += [f"{path}: {a} trained layers + {b - a} identity layers" for path, (a, b) in deepened.items()]
            if "feedback_passes" in init_source:
                init_weights, had = with_feedback_passes(init_weights, model)
                added = model_cfg.feedback_passes - had
                growth.append(f"{had} trained feedback passes + {added} that change nothing yet")
            if "hypotheses" in init_source:
                init_weights, had = with_hypotheses(init_weights, model, cfg.train.seed)
                growth.append(f"{had} trained pose heads + {model_cfg.hypotheses - had} perturbed copies")
            model.load_state_dict(init_weights)
            if ctx.is_main:
                self.log(f"starting from the weights of {init_source['checkpoint']} "
                         f"(after {init_source['step']} updates{''.join(f'; {g}' for g in growth)})")
        last_dir = self.run_dir / "checkpoints" / "last"
        resumed = ckpt.load_checkpoint(last_dir) if self.resume else None
        if resumed is not None:  # the run's own record of what it started from (its grown parameters)
            init_source = resumed.meta.get("init_from")
        optimizer = torch.optim.Adam(parameter_groups(model, cfg.optim.lr, cfg.optim.grown_lr_factor, init_source),
                                     lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay, **adam_options(device))
        scheduler = torch.optim.lr_scheduler.StepLR(optimizer, cfg.optim.decay_every, cfg.optim.decay_factor)
        weights = LossWeights(cfg.loss.translation, cfg.loss.rotation, cfg.loss.shape)
        hypotheses = int(getattr(model_cfg, "hypotheses", 1))
        matched = bool(getattr(model, "matching_in_loss", True))
        # A model with its own objective (e.g. the order predictor) defines training_loss(pred, batch)
        # -> {"total": ...}, and validation_summary(batches) with the metric named selection_metric.
        model_loss = getattr(model, "training_loss", None)
        select = str(getattr(model, "selection_metric", "PA"))
        history: list[dict[str, Any]] = []
        start_epoch, step = 0, 0
        best: dict[str, Any] | None = None
        guard = DivergenceGuard(last_dir)
        if resumed is not None:
            loaded = resumed
            model.load_state_dict(loaded.state_dict)
            state = ckpt.load_training_state(last_dir)
            optimizer.load_state_dict(state["optimizer"])
            scheduler.load_state_dict(state["scheduler"])
            _set_rng_state(state["rng"])
            start_epoch = int(loaded.meta["epoch"]) + 1
            step = int(loaded.meta["step"])
            history = list(loaded.meta.get("history", []))
            best = loaded.meta.get("best")
            guard = DivergenceGuard.from_checkpoint(last_dir, loaded.meta)
            if ctx.is_main:
                self.log(f"resuming {self.run_dir} after epoch {start_epoch} (step {step})")
        epochs_left = max(0, cfg.train.epochs - start_epoch)
        shapes_left = epochs_left * len(self._epoch_order(train_ds, start_epoch, ctx)) if epochs_left else 0
        # bf16 autocast, torch.compile and the fused pool of the PointNet (spaformer.engine.speed)
        speed = configure_step(model, cfg.train, device, shapes=shapes_left, log=self.log)
        if ctx.is_main:
            self.log(f"training step: {speed.describe()}")
        net: nn.Module = model
        if ctx.enabled:
            net = nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda"
                                                      else None)
        writer = self._tensorboard(step) if ctx.is_main else None
        per_rank_batch = max(1, cfg.train.batch_size // ctx.world_size)
        meta_base = {
            "model": ckpt.model_meta(cfg.model_name(), model_cfg),
            "experiment": cfg.to_dict(),
            "data": {"path": str(cfg.data.path), "num_shapes": len(store), "points_per_part": store.points_per_part,
                     "hash": store.content_hash(),
                     "meta_source": store.meta.get("source"),
                     "inputs": dataclasses.asdict(cfg.data.input_config(training=False)),
                     "mix": [{"path": str(s.root), "hash": s.content_hash()} for s in stores[1:]]},
        }
        if init_source is not None:  # the updates before this run's: its model card counts both
            meta_base["init_from"] = init_source
        # a run trained on predicted orders keeps its order predictor in every checkpoint (--order predicted),
        # read once: the files of the predictor it trained with
        attach = {ORDER_PREDICTOR_DIR: ckpt.checkpoint_files(order_model.path)} if order_model is not None else None
        for epoch in range(start_epoch, cfg.train.epochs):
            net.train()
            perm = self._epoch_order(train_ds, epoch, ctx)
            (train_ds.dataset if isinstance(train_ds, Subset) else train_ds).set_epoch(epoch)
            loader = DataLoader(Subset(train_ds, perm), batch_size=per_rank_batch, shuffle=False,
                                collate_fn=collate, num_workers=cfg.data.num_workers)
            sums: dict[str, float] = {}
            seen, t0 = 0, time.perf_counter()
            bar = self._bar(loader, epoch, ctx)
            for batch in bar:
                if order_model is not None:  # a share of the shapes in the order predictor's order
                    share = cfg.data.predicted_order_share
                    batch = with_predicted_orders(batch, order_model, (torch.rand(batch.batch_size) < share).tolist())
                batch = batch.to(device)
                with speed.autocast(device):
                    pred = net(batch)
                guard.check_prediction(pred, epoch + 1, step + 1)  # NaN/inf poses: the weights diverged
                if model_loss is not None:
                    losses = model_loss(pred, batch)
                elif hypotheses > 1:  # (T, K, 8): every pose hypothesis and its confidence
                    losses = hypothesis_loss(pred, batch, weights, cfg.loss.hypothesis_relax, cfg.loss.confidence,
                                             match_points=cfg.loss.matching_points, workers=speed.search_threads)
                else:
                    losses = assembly_loss(pred.float(), batch, weights, matched=matched,
                                           match_points=cfg.loss.matching_points, workers=speed.search_threads)
                total = losses["total"]
                guard.check_step(total, epoch + 1, step + 1)  # NaN/inf: stop (spaformer.engine.divergence)
                optimizer.zero_grad(set_to_none=True)
                total.backward()
                if cfg.optim.grad_clip is not None:
                    nn.utils.clip_grad_norm_(net.parameters(), cfg.optim.grad_clip)
                optimizer.step()
                step += 1
                n = batch.batch_size
                seen += n
                for k, v in losses.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach()) * n
                if hasattr(bar, "set_postfix"):
                    rate = seen * ctx.world_size / max(time.perf_counter() - t0, 1e-9)
                    # detach: float() of a tensor that requires grad warns, and the warning breaks the bar
                    bar.set_postfix(loss=f"{float(total.detach()):.4f}", shapes_per_s=f"{rate:.1f}")
            scheduler.step()
            elapsed = time.perf_counter() - t0
            row: dict[str, Any] = {"epoch": epoch + 1, "step": step, "lr": optimizer.param_groups[0]["lr"]}
            for k, v in sums.items():
                row[f"train_{k}"] = ctx.all_reduce_mean(v / max(seen, 1))
            row["epoch_seconds"] = round(elapsed, 3)
            guard.check_epoch(row.get("train_total", 0.0), epoch + 1, unwrap(net).parameters())  # before any save
            meta_base["loss_reference"] = guard.reference
            is_last = epoch + 1 == cfg.train.epochs
            if ctx.is_main and ((epoch + 1) % cfg.train.val_every == 0 or is_last) and any(len(v) for v in val_sets):
                summary = self._validate(model, stores, device, getattr(train_ds, "weights", None))
                row.update({f"val_{k}": v for k, v in summary.items()})
                if best is None or summary[select] > best[select]:
                    best = {"epoch": epoch + 1, **summary}
                    ckpt.save_checkpoint(self.run_dir / "checkpoints" / "best", unwrap(net),
                                         {**meta_base, "epoch": epoch, "step": step, "metrics": summary,
                                          "best": best}, attachments=attach)
            if ctx.is_main:
                history.append(row)
                self._log_epoch(row, writer)
                epoch_meta = {**meta_base, "epoch": epoch, "step": step, "best": best,
                              "metrics": {k: v for k, v in row.items() if k.startswith("val_")}}
                if (epoch + 1) % cfg.train.checkpoint_every == 0 or is_last:
                    training_state = {"optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                                      "rng": _rng_state()}
                    ckpt.save_checkpoint(last_dir, unwrap(net), {**epoch_meta, "history": history}, training_state,
                                         attachments=attach)
                if cfg.train.snapshot_every and (epoch + 1) % cfg.train.snapshot_every == 0:
                    ckpt.save_checkpoint(self.run_dir / "checkpoints" / snapshot_name(step), unwrap(net), epoch_meta,
                                         attachments=attach)
                write_history_csv(self.run_dir / "metrics.csv", history)
                plot_curves(self.run_dir / "curves.png", history)
            ctx.barrier()
        if writer is not None:
            writer.close()
        best_dir = self.run_dir / "checkpoints" / "best"
        return TrainResult(self.run_dir, best_dir if best_dir.exists() else None, last_dir,
                           best["epoch"] if best else None, best, history)

    # -- helpers ------------------------------------------------------------------------------
    def _order_model(self, log: bool) -> LoadedOrderPredictor | None:
        """The order predictor of ``data.order_predictor`` (on the CPU), or None; it must predict
        the run's ``data.order`` pattern."""
        d = self.cfg.data
        if d.order_predictor is None:
            return None
        order_model = resolve_order_predictor(d.order_predictor)
        if order_model.pattern != d.order:
            raise ckpt.CheckpointError(f"data.order_predictor {d.order_predictor}: predicts {order_model.pattern!r} "
                                       f"orders, but this run trains on {d.order!r} (data.order)")
        if log:
            self.log(f"training on predicted orders: {d.predicted_order_share:.0%} of the shapes in the order of "
                     f"{order_model.path}, the others in {d.order!r}")
        return order_model

    def _validate(self, model: nn.Module, stores: list[AssemblyStore], device: torch.device,
                  weights: list[float] | None = None) -> dict[str, float]:
        """Metrics of the whole validation split (the best checkpoint is chosen by its PA).

        With a training mix, every dataset's validation split is scored; the summary's PA, CA, SR
        and SCD are their means weighted by ``weights`` (the training mixture's, one per store),
        and ``PA@NAME`` etc. are each dataset's own (NAME: the dataset directory's name).
        """
        if len(stores) == 1:
            return self._validate_one(model, stores[0], device)
        d = self.cfg.data
        if weights is None or len(weights) != len(stores):
            raise ValueError(f"validating {len(stores)} datasets needs one mix weight each, got {weights}")
        out: dict[str, float] = {}
        totals: dict[str, float] = {}
        used = 0.0
        for store, w in zip(stores, weights, strict=True):
            if len(store.split(d.val_split)) == 0 or w == 0:
                continue
            one = self._validate_one(model, store, device)
            out.update({f"{k}@{store.root.name}": v for k, v in one.items()})
            for k, v in one.items():
                totals[k] = totals.get(k, 0.0) + w * v
            used += w
        out.update({k: v / used for k, v in totals.items()})
        return out

    def _validate_one(self, model: nn.Module, store: AssemblyStore, device: torch.device) -> dict[str, float]:
        from spaformer.engine.evaluator import evaluate_dataset

        d = self.cfg.data
        summarize = getattr(model, "validation_summary", None)
        if summarize is not None:
            val = AssemblyDataset(store, d.val_split, d.order, self.cfg.train.seed, d.categories,
                                  inputs=d.input_config(training=False))
            loader = DataLoader(val, batch_size=self.cfg.train.eval_batch_size, collate_fn=collate)
            model.eval()
            return summarize(batch.to(device) for batch in loader)
        report = evaluate_dataset(make_predictor(model, device), store, d.val_split, d.order,
                                  batch_size=self.cfg.train.eval_batch_size, progress=False,
                                  categories=d.categories, seed=self.cfg.train.seed,
                                  inputs=d.input_config(training=False))
        overall = report.summary["overall"]
        return {k: float(overall[k]) for k in ("PA", "CA", "SR", "SCD") if overall.get(k) is not None}

    def _bar(self, loader, epoch: int, ctx: DistributedContext):
        if not (self.cfg.train.progress and ctx.is_main):
            return loader
        from spaformer.progress import progress_bar  # a line per 30 s when stderr is not a terminal

        return progress_bar(loader, desc=f"epoch {epoch + 1}/{self.cfg.train.epochs}", unit="batch")

    def _tensorboard(self, step: int):
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self.log("TensorBoard logging is off: the tensorboard package is not installed")
            return None
        return SummaryWriter(str(self.run_dir / "tensorboard"), purge_step=step if step else None)

    def _log_epoch(self, row: dict[str, Any], writer) -> None:
        parts = [f"epoch {row['epoch']}/{self.cfg.train.epochs}", f"loss {row.get('train_total', math.nan):.4f}"]
        for k in ("val_PA", "val_CA", "val_SR", "val_SCD"):
            if k in row:
                parts.append(f"{k[4:]} {row[k]:.2f}")
        parts.append(f"{row['epoch_seconds']:.1f}s")
        self.log("  ".join(parts))
        if writer is not None:
            for k, v in row.items():
                if k != "epoch" and isinstance(v, int | float):
                    writer.add_scalar(k.replace("_", "/", 1), v, row["step"])
            writer.flush()
