"""Shipped weights: listed with their model cards, and found by name wherever a checkpoint is taken,
for any folder of assets/weights (a future ``general`` too); their reports never go into the package."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import spaformer
from spaformer.cli import main
from spaformer.engine import weights


@pytest.fixture
def two_shipped(tmp_path, monkeypatch) -> Path:
    """A weights folder holding the real quickstart weights and a copy named ``general``."""
    root = tmp_path / "weights"
    real = weights.shipped_checkpoint("quickstart")
    shutil.copytree(real, root / "quickstart")
    shutil.copytree(real, root / "general")
    meta = json.loads((root / "general" / "checkpoint.json").read_text())
    meta["step"], meta["metrics"], meta["note"] = 1234, {"PA": 61.234, "SR": 20.0}, "a general model"
    meta["init_from"] = {"checkpoint": "quickstart", "step": 880, "data": "abc"}  # trained on from quickstart
    (root / "general" / "checkpoint.json").write_text(json.dumps(meta))
    monkeypatch.setattr(weights, "_weights_root", lambda: root)
    return root


def test_list_pretrained_reads_the_model_card_from_checkpoint_json():
    meta = json.loads((weights.shipped_checkpoint("quickstart") / "checkpoint.json").read_text())
    cards = spaformer.list_pretrained()
    card = next(c for c in cards if c.name == "quickstart")
    assert [c.name for c in cards] == weights.shipped_names()
    assert card.updates == meta["step"] and card.epoch == meta["epoch"] and card.model == meta["model"]["name"]
    assert card.metrics == pytest.approx(meta["metrics"]) and card.data["num_shapes"] == meta["data"]["num_shapes"]


def test_weights_command_lists_every_shipped_folder(two_shipped, capsys):
    assert main(["weights"]) == 0
    out = capsys.readouterr().out
    assert out.index("general:") < out.index("quickstart:")
    assert "updates: 1234 (epoch" in out and "), after 880 updates of quickstart" in out
    assert out.count("after 880 updates") == 1  # the quickstart card has no init_from
    assert "PA 61.23  SR 20.00" in out and "note:    a general model" in out
    assert "2000 shapes" in out and "256 points per part" in out  # the quickstart data, from its card
    assert main(["weights", "general", "--json"]) == 0
    (card,) = json.loads(capsys.readouterr().out)
    assert card["name"] == "general" and card["updates"] == 1234


def test_the_card_names_the_attached_order_predictor(two_shipped, capsys):
    op = two_shipped / "general" / "order_predictor" / "checkpoint.json"
    meta = json.loads(op.read_text())
    meta["step"], meta["metrics"] = 2000, {"kendall_tau": 0.8481, "exact_match": 39.66}
    meta["init_from"] = {"checkpoint": "general/order_predictor", "step": 1000, "data": None}
    op.write_text(json.dumps(meta))
    assert main(["weights", "general"]) == 0
    out = capsys.readouterr().out
    assert ("  order:   order predictor (diagonal), 2000 updates after 1000 of general/order_predictor; "
            "validation Kendall tau 0.848, exact match 39.7 %") in out
    shutil.rmtree(op.parent)  # without one, no such line
    assert main(["weights", "general", "--json"]) == 0
    (card,) = json.loads(capsys.readouterr().out)
    assert card["order_predictor"] is None
    assert main(["weights", "general"]) == 0
    assert "order predictor" not in capsys.readouterr().out


def test_an_unknown_name_lists_the_shipped_ones(two_shipped, capsys):
    assert main(["weights", "nope"]) == 1
    err = capsys.readouterr().err
    assert "unknown shipped weights 'nope'" in err and "general, quickstart" in err


def test_shipped_names_work_in_evaluate_and_report_into_the_cwd(two_shipped, tiny_dataset_dir, tmp_path,
                                                               monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = sorted(p.name for p in (two_shipped / "general").iterdir())
    assert main(["evaluate", "general", str(tiny_dataset_dir), "--no-progress", "--device", "cpu"]) == 0
    report = work / "runs" / "eval" / "general" / "test" / "metrics.json"
    meta = json.loads(report.read_text())["meta"]
    assert meta["checkpoint"]["shipped"] == "general" and meta["dataset"] == str(tiny_dataset_dir)
    assert sorted(p.name for p in (two_shipped / "general").iterdir()) == before  # nothing written there
    capsys.readouterr()
    assert main(["evaluate", "general", str(tiny_dataset_dir), "--no-progress"]) == 1  # report exists
    assert "already holds a report" in capsys.readouterr().err
    assert main(["evaluate", "general", str(tiny_dataset_dir), "--no-progress", "--overwrite"]) == 0


def test_shipped_weights_without_a_dataset_ask_for_one(capsys):
    assert main(["evaluate", "quickstart", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "shipped weights 'quickstart' does not record its dataset; give DATASET" in err


def test_shipped_names_work_in_assemble_and_load(two_shipped, hand, tmp_path):
    import numpy as np

    files = []
    for i, part in enumerate(hand.table_parts()):
        files.append(tmp_path / f"p{i}.npy")
        np.save(files[-1], part.astype(np.float32))
    assert main(["assemble", "general", *map(str, files), "--out", str(tmp_path / "out"), "--device", "cpu"]) == 0
    poses = json.loads((tmp_path / "out" / "poses.json").read_text())
    assert Path(poses["checkpoint"]).name == "general"
    assert Path(spaformer.load("general").checkpoint).name == "general"
