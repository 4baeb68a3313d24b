"""A tiny SPAFormer training config on a tiny dataset: seconds per epoch on one CPU thread."""

from __future__ import annotations

from pathlib import Path

from spaformer.engine.config import ExperimentConfig, load_config

TINY_SPAFORMER = [
    "model.pointnet_widths=[16,32]", "model.feature_dim=32", "model.d_model=32", "model.num_heads=4",
    "model.ffn_dim=64", "model.num_layers=2", "model.dropout=0.0", "model.max_parts=8",
]


def tiny_config(data: Path, out: Path, *extra: str) -> ExperimentConfig:
    """The quickstart config shrunk to :data:`TINY_SPAFORMER`, 3 epochs at batch 4, on ``data``
    into ``out``; ``extra``: further overrides."""
    return load_config("quickstart", [*TINY_SPAFORMER, f"data.path={data}", f"train.out_dir={out}",
                                      "train.epochs=3", "train.batch_size=4", "train.val_every=1",
                                      "train.progress=false", "train.threads=1", "loss.matching_points=16",
                                      *extra])
