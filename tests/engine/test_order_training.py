"""`spaformer train` trains the order predictor from its config; the best epoch is by Kendall tau."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from spaformer.engine.config import load_config
from spaformer.engine.ordering import attach_order_predictor, load_order_predictor, order_predictor_dir
from spaformer.engine.trainer import Trainer

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "order" / "quickstart-diagonal.yaml"
TINY = ["model.pointnet_widths=[8,16]", "model.feature_dim=16", "model.d_model=16", "model.num_layers=1",
        "model.num_heads=2", "model.ffn_dim=32", "train.epochs=2", "train.val_every=1", "train.batch_size=4",
        "train.progress=false", "train.device=cpu"]


def test_order_config_trains_and_attaches(tiny_dataset, tmp_path):
    cfg = load_config(CONFIG, [*TINY, f"data.path={tiny_dataset}", f"train.out_dir={tmp_path / 'run'}"])
    result = Trainer(cfg, log=lambda s: None).fit()
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    taus = [float(r["val_kendall_tau"]) for r in rows]
    assert len(rows) == 2 and all(-1 <= t <= 1 for t in taus) and "val_PA" not in rows[0]
    assert result.best_epoch == 1 + max(range(2), key=lambda i: (taus[i], -i))  # first epoch of the best tau
    meta = json.loads((result.best_checkpoint / "checkpoint.json").read_text())
    assert meta["model"]["name"] == "order_predictor" and "kendall_tau" in meta["metrics"]
    # it loads as an order predictor and attaches to a pose checkpoint of the same pattern
    assert load_order_predictor(result.best_checkpoint).pattern == "diagonal"
    pose = tmp_path / "pose"
    pose.mkdir()
    (pose / "checkpoint.json").write_text(json.dumps({**meta, "model": {"name": "spaformer", "config": {}}}))
    attach_order_predictor(pose, tmp_path / "run")
    assert order_predictor_dir(pose) is not None
