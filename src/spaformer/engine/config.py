"""Experiment configs: dataclasses loaded from YAML, with dotted command-line overrides.

``spaformer train configs/quickstart.yaml train.epochs=5 model.d_model=128``. Every key is checked:
an unknown or mistyped key is an error that names it (and the closest known key), as is a value of
the wrong type or out of range. The model section is validated by the model registry against the
named model's own config dataclass.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from spaformer.data.augment import MergeConfig
from spaformer.data.inputs import InputConfig
from spaformer.data.orders import ORDER_PATTERNS
from spaformer.safety import MAX_SEED, check_parallelism, not_a_file


class ConfigError(ValueError):
    """A config file or override is malformed; the message names the key and the problem."""


@dataclass
class DataConfig:
    """Which data and how it is fed. ``path``: a packed dataset directory (relative paths are
    resolved against the working directory; ``$SPAFORMER_DATA`` overrides the quickstart default).

    points_per_part: points of each part the model reads (null: every stored point); resample: a
    fresh random subset every epoch; jitter: Gaussian noise (std, normalised units) on the model's
    points in training; merge_probability / merge_max_members: part merging
    (:mod:`spaformer.data.augment`); mix: further datasets whose training splits are trained on
    with ``path``'s, mix_weights: one sampling weight per dataset (``path`` first; null: their
    sizes); epoch_shapes: shapes per epoch (null: every training shape once). Validation runs on
    every dataset's validation split.

    order_predictor / predicted_order_share: train a pose model on the orders it will get at test
    time: each training shape is, with probability ``predicted_order_share``, put into the order
    that this order predictor gives (an order-predictor checkpoint, or a pose checkpoint or
    shipped name with one attached; it must predict ``order``'s pattern), else into ``order``.
    Validation stays in ``order`` (the ground truth's).
    """

    path: str = "data/synthetic-quickstart"
    order: str = "diagonal"
    categories: list[str] | None = None
    train_split: str = "train"
    val_split: str = "val"
    test_split: str = "test"
    num_workers: int = 0
    max_train_shapes: int | None = None
    # What the model sees (spaformer.data.inputs) and the training augmentations.
    points_per_part: int | None = None
    resample: bool = False
    jitter: float = 0.0
    merge_probability: float = 0.0
    merge_max_members: int = 3
    # A training mix (spaformer.data.mixture): further datasets trained on with ``path``.
    mix: list[str] | None = None
    mix_weights: list[float] | None = None
    epoch_shapes: int | None = None
    # Training on predicted orders (spaformer.engine.ordering.with_predicted_orders).
    order_predictor: str | None = None
    predicted_order_share: float = 0.0

    def input_config(self, training: bool = True) -> InputConfig:
        """The model's input draw; for evaluation the same points without resampling or jitter."""
        cfg = InputConfig(self.points_per_part, self.resample, self.jitter)
        return cfg if training else cfg.for_evaluation()

    def merge_config(self) -> MergeConfig:
        return MergeConfig(self.merge_probability, self.merge_max_members)

    def dataset_paths(self) -> list[str]:
        """``path`` then every ``mix`` dataset."""
        return [self.path, *(self.mix or [])]

    def validate(self) -> None:
        if self.order not in ORDER_PATTERNS:
            raise ConfigError(f"data.order: unknown order pattern {self.order!r}; choose from "
                              f"{', '.join(ORDER_PATTERNS)}")
        if self.num_workers < 0:
            raise ConfigError(f"data.num_workers must be >= 0, got {self.num_workers}")
        check_parallelism(self.num_workers, "data.num_workers")
        if self.max_train_shapes is not None and self.max_train_shapes < 1:
            raise ConfigError(f"data.max_train_shapes must be >= 1 or null, got {self.max_train_shapes}")
        try:
            self.input_config()
            self.merge_config()
        except ValueError as e:
            raise ConfigError(f"data: {e}") from None
        if self.merge_probability > 0 and self.order == "given":
            raise ConfigError("data.merge_probability > 0 needs a computed data.order: a 'given' order names "
                              "the original parts")
        paths = self.dataset_paths()
        if self.mix_weights is not None:
            if len(self.mix_weights) != len(paths):
                raise ConfigError(f"data.mix_weights: {len(self.mix_weights)} weights for {len(paths)} datasets "
                                  f"(data.path and data.mix)")
            if any(not (w >= 0) for w in self.mix_weights) or not sum(self.mix_weights) > 0:
                raise ConfigError(f"data.mix_weights must be >= 0 and not all 0, got {self.mix_weights}")
        if self.epoch_shapes is not None and self.epoch_shapes < 1:
            raise ConfigError(f"data.epoch_shapes must be >= 1 or null, got {self.epoch_shapes}")
        if not 0.0 <= self.predicted_order_share <= 1.0:
            raise ConfigError(f"data.predicted_order_share must be from 0 to 1, got {self.predicted_order_share}")
        if (self.order_predictor is None) != (self.predicted_order_share == 0):
            raise ConfigError("data.order_predictor and data.predicted_order_share > 0 go together (got "
                              f"order_predictor={self.order_predictor!r}, predicted_order_share="
                              f"{self.predicted_order_share})")


@dataclass
class OptimConfig:
    """Adam with a step decay: ``lr * decay_factor ** (epoch // decay_every)`` (the paper: 1.5e-4,
    x0.8 every 80 epochs). grown_lr_factor: the learning rate of the fresh parameters that
    ``train.grow_layers`` (the new layers), ``train.grow_feedback`` (the new passes' feedback
    embeddings; their encoders and heads are copies of trained ones) or ``train.grow_hypotheses``
    (the confidence head and the new pose heads, copies that have to move away from the trained
    one) add to the
    ``train.init_from`` weights is ``lr`` times this (1: the same rate; they start from nothing
    learned, the others from a trained model that a fine-tune's small ``lr`` should not shake)."""

    lr: float = 1.5e-4
    weight_decay: float = 0.0
    decay_every: int = 80
    decay_factor: float = 0.8
    grad_clip: float | None = 1.0
    grown_lr_factor: float = 1.0

    def validate(self) -> None:
        if not 0 < self.grown_lr_factor < float("inf"):
            raise ConfigError(f"optim.grown_lr_factor must be a finite number > 0, got {self.grown_lr_factor}")
        if not 0 < self.lr < float("inf"):
            raise ConfigError(f"optim.lr must be a finite number > 0, got {self.lr}")
        if self.weight_decay < 0:
            raise ConfigError(f"optim.weight_decay must be >= 0, got {self.weight_decay}")
        if self.decay_every < 1:
            raise ConfigError(f"optim.decay_every must be >= 1, got {self.decay_every}")
        if not 0 < self.decay_factor <= 1:
            raise ConfigError(f"optim.decay_factor must be in (0, 1], got {self.decay_factor}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ConfigError(f"optim.grad_clip must be > 0 or null, got {self.grad_clip}")


@dataclass
class LossConfig:
    """Loss weights (the paper's lambda_t, lambda_r, lambda_s) and the matching point subset.

    For a model with ``model.hypotheses`` K > 1 (:func:`spaformer.scoring.losses.hypothesis_loss`):
    hypothesis_relax: the share of each term taken from the mean over all K hypotheses instead of
    each shape's best one; confidence: the weight of the confidence head's cross-entropy."""

    translation: float = 1.0
    rotation: float = 10.0
    shape: float = 1.0
    matching_points: int | None = 100
    hypothesis_relax: float = 0.05
    confidence: float = 0.1

    def validate(self) -> None:
        if not 0 <= self.hypothesis_relax <= 1:
            raise ConfigError(f"loss.hypothesis_relax must be from 0 to 1, got {self.hypothesis_relax}")
        for key in ("translation", "rotation", "shape", "confidence"):
            if getattr(self, key) < 0:
                raise ConfigError(f"loss.{key} must be >= 0, got {getattr(self, key)}")
        if self.matching_points is not None and self.matching_points < 1:
            raise ConfigError(f"loss.matching_points must be >= 1 or null, got {self.matching_points}")


@dataclass
class TrainConfig:
    """The training loop. ``out_dir``: the run directory (checkpoints, logs, curves, reports).

    bf16: autocast to bfloat16, ``auto`` (on where the CPU has AMX or AVX-512 BF16, or the GPU
    supports bf16), true or false; fused_pointnet_pool: the PointNet's last layer and max-pool in
    chunks (same results, a fraction of the memory); compile: ``torch.compile`` the PointNet,
    ``auto`` (on for runs of 16,000 training shapes or more on a CPU with a C++ compiler), true
    or false.
    All three: :mod:`spaformer.engine.speed`.
    snapshot_every: also keep the weights of every N-th epoch, for good, in
    ``checkpoints/step-<updates>/`` (a learning curve on a test set; null: none).
    init_from: start from the weights of this checkpoint (a checkpoint directory, a run directory:
    its best checkpoint, or the name of shipped weights, e.g. ``general``) instead of a random
    initialisation; the model config must be the checkpoint's. The optimizer, the learning-rate
    schedule and the update count start fresh; ``--resume`` continues the run's own checkpoint
    and does not read it again.
    grow_layers: let ``init_from`` have fewer transformer layers (``model.num_layers``) than this
    run, its config otherwise the same: the extra layers are appended and start as identities,
    so the deeper model first predicts exactly what the checkpoint did
    (:mod:`spaformer.models.growth`; pre-norm models only).
    grow_feedback: let ``init_from`` have fewer pose feedback passes (``model.feedback_passes``)
    than this run, its config otherwise the same: each new pass starts as a copy of the one
    before with a zero feedback embedding, so the model first predicts exactly what the
    checkpoint did (:mod:`spaformer.models.pose_feedback`).
    grow_hypotheses: let ``init_from`` have fewer pose hypotheses (``model.hypotheses``) than this
    run, its config otherwise the same: the new pose heads start as perturbed copies of the
    trained one and the confidence head chooses the first, so the model first predicts exactly
    what the checkpoint did (:mod:`spaformer.models.pose_hypotheses`).
    """

    epochs: int = 800
    batch_size: int = 128
    seed: int = 0
    val_every: int = 1
    checkpoint_every: int = 1
    device: str = "auto"
    threads: int | None = None
    bf16: Literal["auto"] | bool = "auto"
    fused_pointnet_pool: bool = False
    compile: Literal["auto"] | bool = "auto"
    snapshot_every: int | None = None
    init_from: str | None = None
    grow_layers: bool = False
    grow_feedback: bool = False
    grow_hypotheses: bool = False
    progress: bool = True
    out_dir: str = "runs/experiment"
    eval_batch_size: int = 64

    def validate(self) -> None:
        for key in ("epochs", "batch_size", "val_every", "checkpoint_every", "eval_batch_size"):
            if getattr(self, key) < 1:
                raise ConfigError(f"train.{key} must be >= 1, got {getattr(self, key)}")
        if self.snapshot_every is not None and self.snapshot_every < 1:
            raise ConfigError(f"train.snapshot_every must be >= 1 or null, got {self.snapshot_every}")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"train.threads must be >= 1 or null, got {self.threads}")
        if not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"train.seed must be an integer from 0 to {MAX_SEED}, got {self.seed}")
        if self.threads is not None:
            check_parallelism(self.threads, "train.threads")
        if not (isinstance(self.bf16, bool) or self.bf16 == "auto"):
            raise ConfigError(f"train.bf16 must be auto, true or false, got {self.bf16!r}")
        if not (isinstance(self.compile, bool) or self.compile == "auto"):
            raise ConfigError(f"train.compile must be auto, true or false, got {self.compile!r}")
        if self.device not in ("auto", "cpu") and not self.device.startswith("cuda"):
            raise ConfigError(f"train.device must be auto, cpu or cuda[:N], got {self.device!r}")
        if self.init_from is not None and not (isinstance(self.init_from, str) and self.init_from.strip()):
            raise ConfigError(f"train.init_from must be a checkpoint path or shipped weights name, got "
                              f"{self.init_from!r}")
        if not isinstance(self.grow_layers, bool):
            raise ConfigError(f"train.grow_layers must be true or false, got {self.grow_layers!r}")
        if self.grow_layers and self.init_from is None:
            raise ConfigError("train.grow_layers needs train.init_from (the checkpoint with fewer layers)")
        if not isinstance(self.grow_feedback, bool):
            raise ConfigError(f"train.grow_feedback must be true or false, got {self.grow_feedback!r}")
        if self.grow_feedback and self.init_from is None:
            raise ConfigError("train.grow_feedback needs train.init_from (the checkpoint with fewer feedback passes)")
        if not isinstance(self.grow_hypotheses, bool):
            raise ConfigError(f"train.grow_hypotheses must be true or false, got {self.grow_hypotheses!r}")
        if self.grow_hypotheses and self.init_from is None:
            raise ConfigError("train.grow_hypotheses needs train.init_from (the checkpoint with fewer pose hypotheses)")


@dataclass
class ExperimentConfig:
    """A whole experiment. ``model`` holds ``name`` (a registered model) and that model's options."""

    name: str = "experiment"
    model: dict[str, Any] = field(default_factory=lambda: {"name": "spaformer"})
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def validate(self) -> ExperimentConfig:
        self.data.validate()
        self.optim.validate()
        self.loss.validate()
        self.train.validate()
        self.model_config()  # validates the model section
        return self

    def model_name(self) -> str:
        name = self.model.get("name")
        if not isinstance(name, str):
            raise ConfigError("model.name must name a registered model, e.g. 'spaformer'")
        return name

    def model_config(self) -> Any:
        from spaformer.models.registry import make_model_config

        options = {k: v for k, v in self.model.items() if k != "name"}
        try:
            return make_model_config(self.model_name(), options)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"model: {e}") from e

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_SECTIONS = {"data": DataConfig, "optim": OptimConfig, "loss": LossConfig, "train": TrainConfig}


def _suggest(key: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Check ``value`` against a dataclass field type (bool, int, float, str, lists, optionals)."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], where)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, str):  # YAML 1.1 reads "1e-3" (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is list:
        if isinstance(value, str):
            value = [v for v in value.split(",") if v]
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        return [_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value)]
    return value


def _build_section(cls: type, values: Mapping[str, Any], section: str) -> Any:
    if not isinstance(values, Mapping):
        raise ConfigError(f"{section}: expected a mapping of options, got {values!r}")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(f"unknown config key {section}.{key}{_suggest(key, known)}")
        kwargs[key] = _coerce(value, hints[key], f"{section}.{key}")
    return cls(**kwargs)


def config_from_dict(raw: Mapping[str, Any]) -> ExperimentConfig:
    """An :class:`ExperimentConfig` from nested mappings (as loaded from YAML), validated."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"a config must be a mapping of sections, got {type(raw).__name__}")
    known = ["name", "model", *_SECTIONS]
    for key in raw:
        if key not in known:
            raise ConfigError(f"unknown config section {key!r}{_suggest(str(key), known)}")
    kwargs: dict[str, Any] = {}
    if "name" in raw:
        kwargs["name"] = _coerce(raw["name"], str, "name")
    if "model" in raw:
        if not isinstance(raw["model"], Mapping):
            raise ConfigError("model: expected a mapping with 'name' and the model's options")
        kwargs["model"] = dict(raw["model"])
    for section, cls in _SECTIONS.items():
        if section in raw and raw[section] is not None:
            kwargs[section] = _build_section(cls, raw[section], section)
    return ExperimentConfig(**kwargs).validate()


def _is_number_list(text: str) -> bool:
    """'16,32' or '1e-3, 2': comma-separated numbers (a list written without its YAML brackets)."""
    for word in text.split(","):
        try:
            float(word)
        except ValueError:
            return False
    return True


def parse_overrides(overrides: Sequence[str]) -> dict[str, Any]:
    """``["train.epochs=5", "model.d_model=64"]`` -> nested dict; values parsed as YAML scalars."""
    out: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like section.key=value")
        key, _, text = item.partition("=")
        path = [p for p in key.strip().split(".") if p]
        if not path:
            raise ConfigError(f"override {item!r} has an empty key")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError as e:
            raise ConfigError(f"override {item!r}: the value is not valid YAML ({_yaml_problem(e)})") from e
        if isinstance(value, str) and "," in value and _is_number_list(value):
            raise ConfigError(f"override {item!r}: {key.strip()} looks like a list without brackets; write "
                              f"{key.strip()}=[{value}]")
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r} conflicts with another override")
        node[path[-1]] = value
    return out


def merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive merge of nested mappings (``update`` wins)."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


BUILTIN_CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


def resolve_config_path(name: str | os.PathLike) -> Path:
    """A config file from a path, or a built-in config name such as ``quickstart`` or ``paper/chair``."""
    p = Path(name)
    if p.is_file():
        return p
    builtin = BUILTIN_CONFIG_DIR / (str(name) if str(name).endswith(".yaml") else f"{name}.yaml")
    if builtin.is_file():
        return builtin
    known = sorted(str(f.relative_to(BUILTIN_CONFIG_DIR).with_suffix("")) for f in BUILTIN_CONFIG_DIR.rglob("*.yaml"))
    if os.path.lexists(p):  # a folder, FIFO or device: say what it is, not "does not exist"
        raise ConfigError(f"config file {not_a_file(p)}")
    raise ConfigError(f"config file {p} does not exist and is not a built-in config{_suggest(str(name), known)} "
                      f"(built-in: {', '.join(known)})")


def _yaml_problem(e: yaml.YAMLError) -> str:
    """A YAML error on one line: ``line L, column C: problem``."""
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None) or str(e)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return " ".join(f"{where}{problem}".split())


def read_config_file(path: str | os.PathLike, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The raw mapping of a YAML config; a ``base: OTHER.yaml`` key (relative to the file) is loaded
    first and this file's keys are merged over it."""
    p = resolve_config_path(path).resolve()
    if p in _seen:
        raise ConfigError(f"{p}: its 'base' chain includes itself")
    try:
        loaded = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML ({_yaml_problem(e)})") from e
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{p}: a config must be a mapping of sections")
    base = loaded.pop("base", None)
    if base is None:
        return loaded
    if not isinstance(base, str):
        raise ConfigError(f"{p}: 'base' must be the path of another config file")
    return merge(read_config_file(p.parent / base, (*_seen, p)), loaded)


def load_config(path: str | os.PathLike | None, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Load a YAML experiment config (a path or a built-in name) and apply dotted overrides; errors
    name the file and key."""
    raw: dict[str, Any] = read_config_file(path) if path is not None else {}
    raw = merge(raw, parse_overrides(overrides))
    try:
        return config_from_dict(raw)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}" if path is not None else str(e)) from e
