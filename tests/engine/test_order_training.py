"""`spaformer train` trains the order predictor from its config; the best epoch is by Kendall tau."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from spaformer.engine.config import load_config
from spaformer.engine.ordering import attach_order_predictor, load_order_predictor, order_predictor_dir
from spaformer.engine.trainer import Trainer
from testkit.configs import tiny_config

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


def test_a_pose_model_trains_on_the_order_predictors_orders(tiny_dataset, tmp_path):
    import numpy as np
    import pytest
    import torch

    from spaformer.data.loader import AssemblyDataset, collate
    from spaformer.data.reorder import reorder_batch
    from spaformer.data.store import open_dataset
    from spaformer.engine.checkpoint import CheckpointError
    from spaformer.engine.config import ConfigError
    from spaformer.engine.ordering import predicted_orders, resolve_order_predictor, with_predicted_orders

    order_run = tmp_path / "order"
    Trainer(load_config(CONFIG, [*TINY, f"data.path={tiny_dataset}", f"train.out_dir={order_run}"]),
            log=lambda s: None).fit()
    order_model = resolve_order_predictor(order_run)
    ds = AssemblyDataset(open_dataset(tiny_dataset), "train", "diagonal")
    batch = collate([ds[i] for i in range(3)])
    pred = predicted_orders(order_model, batch)
    assert with_predicted_orders(batch, order_model, [False] * 3) is batch
    mixed = with_predicted_orders(batch, order_model, [True, False, True])
    offsets = batch.part_offsets.tolist()
    for b in range(3):
        sl = slice(offsets[b], offsets[b + 1])
        expect = pred[b] if b != 1 else np.arange(offsets[b + 1] - offsets[b])
        assert torch.equal(mixed.poses[sl], batch.poses[sl][expect])  # slot k holds old slot expect[k]
        assert torch.equal(mixed.orders[sl], batch.orders[sl][expect])
    # the orders do not depend on the slot order they are asked in: they are predicted from the
    # parts in source order (the same source parts in the same sequence)
    reverse = [np.arange(offsets[b + 1] - offsets[b])[::-1].copy() for b in range(3)]
    flipped = reorder_batch(batch, reverse)
    again = predicted_orders(order_model, flipped)
    for b in range(3):
        sl = slice(offsets[b], offsets[b + 1])
        assert torch.equal(flipped.orders[sl][again[b]], batch.orders[sl][pred[b]])
    # a pose model trains on them
    logs: list[str] = []
    cfg = tiny_config(tiny_dataset, tmp_path / "pose", "train.epochs=1", f"data.order_predictor={order_run}",
                      "data.predicted_order_share=0.5")
    result = Trainer(cfg, log=logs.append).fit()
    assert any(s.startswith("training on predicted orders: 50% of the shapes") for s in logs)
    assert result.history[0]["train_total"] > 0
    for saved in (result.last_checkpoint, result.best_checkpoint):  # kept with the weights: --order predicted
        assert load_order_predictor(order_predictor_dir(saved)).pattern == "diagonal"
    assert resolve_order_predictor(tmp_path / "pose").path == result.best_checkpoint / "order_predictor"
    with pytest.raises(CheckpointError, match="predicts 'diagonal' orders, but this run trains on 'top_to_bottom'"):
        Trainer(tiny_config(tiny_dataset, tmp_path / "other", "data.order=top_to_bottom",
                            f"data.order_predictor={order_run}", "data.predicted_order_share=1"),
                log=lambda s: None).fit()
    assert not (tmp_path / "other").exists()
    plain = Trainer(tiny_config(tiny_dataset, tmp_path / "plain", "train.epochs=1"), log=lambda s: None).fit()
    assert order_predictor_dir(plain.last_checkpoint) is None
    with pytest.raises(CheckpointError, match="with no order_predictor/"):
        resolve_order_predictor(tmp_path / "plain")
    with pytest.raises(ConfigError, match="go together"):
        tiny_config(tiny_dataset, tmp_path / "x", "data.predicted_order_share=0.5")
