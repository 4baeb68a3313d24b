"""Shipped weights: found in the package, loadable, stripped of machine-specific metadata."""

from __future__ import annotations

import json

import pytest
import torch

import spaformer
from spaformer.engine.checkpoint import CheckpointError, load_checkpoint, model_meta, save_checkpoint
from spaformer.engine.weights import (
    DEFAULT_WEIGHTS,
    export_checkpoint,
    resolve_weights,
    shipped_checkpoint,
    shipped_meta,
    shipped_names,
)
from spaformer.models.registry import build_model, make_model_config


def _strings(obj):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield str(k)
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


def test_quickstart_is_shipped_and_builds_its_model():
    assert "quickstart" in shipped_names()
    d = shipped_checkpoint("quickstart")
    # The pose model and its order predictor (the default order of assemble and demo).
    assert sorted(p.name for p in d.iterdir()) == ["checkpoint.json", "model.safetensors", "order_predictor"]
    assert sorted(p.name for p in (d / "order_predictor").iterdir()) == ["checkpoint.json", "model.safetensors"]
    assert (d / "model.safetensors").stat().st_size < 8 * 2**20
    ck = load_checkpoint(d)
    model = ck.build_model()
    assert sum(p.numel() for p in model.parameters()) > 0
    assert ck.meta["data"]["points_per_part"] > 0


def test_shipped_metadata_has_no_history_nor_paths():
    meta = json.loads((shipped_checkpoint() / "checkpoint.json").read_text())
    assert "history" not in meta
    assert {"model", "epoch", "metrics", "versions", "data"} <= set(meta)
    assert not [s for s in _strings(meta) if s.startswith("/") or "/tmp" in s or "\\" in s]


def test_load_accepts_the_shipped_name():
    asm = spaformer.load("quickstart")
    assert asm.checkpoint == str(shipped_checkpoint("quickstart"))
    assert asm.n_points == load_checkpoint(shipped_checkpoint("quickstart")).meta["data"]["points_per_part"]


def test_load_without_a_name_takes_the_default_weights():
    assert spaformer.load().checkpoint == str(shipped_checkpoint(DEFAULT_WEIGHTS))


def test_unknown_name_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match=r"unknown shipped weights 'nope' \(shipped: .*quickstart"):
        shipped_checkpoint("nope")
    with pytest.raises(CheckpointError, match="no such checkpoint .*nor the name of shipped weights"):
        resolve_weights(tmp_path / "missing")
    assert resolve_weights(tmp_path) == tmp_path  # an existing path is taken as a path


def test_shipped_meta_keeps_the_model_and_drops_the_rest():
    meta = {"format": "spaformer-checkpoint", "version": 1, "model": {"name": "m", "config": {"a": 1}},
            "epoch": 3, "step": 9, "metrics": {"PA": 1.0}, "versions": {"torch": "x"},
            "history": [{"epoch": 0}], "best": {"PA": 1.0},
            "data": {"path": "/abs/data", "points_per_part": 7, "num_shapes": 2},
            "experiment": {"data": {"path": "/abs/data", "order": "diagonal"},
                           "train": {"out_dir": "/abs/run", "epochs": 4}}}
    out = shipped_meta(meta)
    assert set(out) == {"format", "version", "model", "epoch", "step", "metrics", "versions", "data",
                        "experiment"}
    assert out["data"] == {"points_per_part": 7, "num_shapes": 2}
    assert out["experiment"] == {"data": {"order": "diagonal"}, "train": {"epochs": 4}}
    with pytest.raises(CheckpointError, match="points_per_part"):
        shipped_meta({**meta, "data": {}})


def test_shipped_meta_names_a_training_mix_without_paths():
    meta = {"model": {"name": "m"}, "data": {"path": "/abs/synthetic-full", "hash": "sha256:a", "points_per_part": 7,
                                             "mix": [{"path": "/abs/flatpack", "hash": "sha256:b"}]}}
    assert shipped_meta(meta)["data"]["hash"] == "sha256:a"  # what a run started from them records
    assert shipped_meta(meta)["data"]["mix"] == [{"name": "synthetic-full", "hash": "sha256:a"},
                                                 {"name": "flatpack", "hash": "sha256:b"}]


def test_export_copies_weights_only(tmp_path):
    cfg = make_model_config("spaformer", {"max_parts": 4, "pointnet_widths": [8], "feature_dim": 8,
                                          "d_model": 8, "num_layers": 1, "num_heads": 2, "ffn_dim": 16})
    model = build_model("spaformer", cfg)
    src = save_checkpoint(tmp_path / "ck", model, {"model": model_meta("spaformer", cfg), "epoch": 1,
                                                   "data": {"points_per_part": 16}, "history": [1]},
                          training_state={"x": torch.zeros(1)})
    dst = export_checkpoint(src, tmp_path / "shipped")
    assert sorted(p.name for p in dst.iterdir()) == ["checkpoint.json", "model.safetensors"]
    load_checkpoint(dst).build_model()
    with pytest.raises(FileExistsError):
        export_checkpoint(src, dst)


def test_shipped_label_names_shipped_weights_and_their_sub_directories(tmp_path):
    from spaformer.engine.weights import shipped_checkpoint, shipped_label

    general = shipped_checkpoint("general")
    assert shipped_label(general) == "general"
    assert shipped_label(general / "order_predictor") == "general/order_predictor"
    assert shipped_label(general.parent) is None  # the folder of all shipped weights is not one of them
    assert shipped_label(tmp_path) is None


def _tiny_checkpoint(path, step, init_from=None):
    cfg = make_model_config("spaformer", {"max_parts": 4, "pointnet_widths": [8], "feature_dim": 8,
                                          "d_model": 8, "num_layers": 1, "num_heads": 2, "ffn_dim": 16})
    meta = {"model": model_meta("spaformer", cfg), "epoch": 1, "step": step, "data": {"points_per_part": 16}}
    if init_from is not None:
        meta["init_from"] = init_from
    return save_checkpoint(path, build_model("spaformer", cfg), meta)


def test_export_completes_the_init_from_chain_of_runs_that_still_exist(tmp_path):
    from spaformer.engine.weights import init_lineage, with_lineage

    grand = {"checkpoint": "general/order_predictor", "step": 1000, "data": None}
    parent = _tiny_checkpoint(tmp_path / "parent", 2000, grand)
    child = _tiny_checkpoint(tmp_path / "child", 6000, {"checkpoint": str(parent), "step": 2000, "data": None})
    shipped = json.loads((export_checkpoint(child, tmp_path / "out") / "checkpoint.json").read_text())
    assert shipped["init_from"] == {"checkpoint": str(parent), "step": 2000, "data": None, "init_from": grand}
    assert init_lineage(shipped["init_from"], "updates of") == (f"2000 updates of {parent}, after 1000 of "
                                                                "general/order_predictor")
    # not followed: a directory whose update count is not the recorded one, a path that is gone,
    # a shipped name (its weights change when new ones are shipped)
    for record in ({"checkpoint": str(parent), "step": 1999}, {"checkpoint": str(tmp_path / "gone"), "step": 2000},
                   grand):
        meta = {"init_from": dict(record)}
        assert with_lineage(meta) == meta and "init_from" not in with_lineage(meta)["init_from"]
    inside = {"init_from": {"checkpoint": str(shipped_checkpoint("general") / "order_predictor"), "step": 1}}
    assert with_lineage(inside)["init_from"]["checkpoint"] == "general/order_predictor"
    looped = {"step": 1, "checkpoint": "x"}
    looped["init_from"] = looped  # a record that contains itself is cut off, not followed forever
    assert init_lineage(looped).count("1 of x") == 32


def test_export_over_the_weights_it_was_trained_from_names_them_as_replaced(tmp_path):
    old = export_checkpoint(_tiny_checkpoint(tmp_path / "old", 6500, {"checkpoint": "x", "step": 3}),
                            tmp_path / "shipped")
    run = _tiny_checkpoint(tmp_path / "run", 2000, {"checkpoint": str(old), "step": 6500, "data": None})
    meta = json.loads((export_checkpoint(run, old, overwrite=True) / "checkpoint.json").read_text())
    # the name now means the new weights: the record says so and keeps what the old ones came from
    assert meta["init_from"] == {"checkpoint": f"{old} (as shipped before these)", "step": 6500, "data": None,
                                 "init_from": {"checkpoint": "x", "step": 3}}
    # two exports on: the run trained from the first is trained on again and shipped under the same
    # name; the first weights, deeper in the chain, are named as shipped before too, not followed
    again = _tiny_checkpoint(tmp_path / "again", 3000, {"checkpoint": str(run), "step": 2000, "data": None})
    meta = json.loads((export_checkpoint(again, old, overwrite=True) / "checkpoint.json").read_text())
    assert meta["init_from"] == {"checkpoint": str(run), "step": 2000, "data": None,
                                 "init_from": {"checkpoint": f"{old} (as shipped before these)", "step": 6500,
                                               "data": None}}
