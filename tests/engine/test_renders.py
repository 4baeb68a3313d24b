"""``evaluate --render N``: pictures and viewer pages of the best and worst shapes."""

from __future__ import annotations

import json
import re

from spaformer.cli import main
from spaformer.data.store import open_dataset
from spaformer.engine.renders import render_shape, safe_name
from spaformer.scoring.predictors import parse_predictor


def test_safe_name():
    assert safe_name("table/t 01") == "table_t_01" and safe_name("//") == "shape"


def test_gt_predictor_renders_a_perfect_shape(tiny_dataset, tmp_path):
    store = open_dataset(tiny_dataset)
    predict = parse_predictor("gt", store, "diagonal", 0)
    png, html, rec = render_shape(predict, store, 0, "diagonal", 0, tmp_path / "s0")
    assert rec.pa == 1.0 and png.read_bytes()[:4] == b"\x89PNG"
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', html.read_text(), re.S).group(1))
    assert data["hasGT"] and len(data["parts"]) == 5
    assert all(p["pred"] == p["gt"] and p["error"] < 1e-9 and p["correct"] for p in data["parts"])
    assert data["summary"].startswith("PA 100.0% · SR 100.0% · SCD×1e3 0.000")


def test_evaluate_render_writes_best_and_worst(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["evaluate", "--predictor", "noisy-gt:0.05", str(tiny_dataset), "--no-progress"]
    assert main([*args, "--render", "1"]) == 1
    assert "--render with --predictor needs --out DIR" in capsys.readouterr().err
    assert main([*args, "--out", str(out), "--render", "1"]) == 0
    names = sorted(p.name for p in (out / "renders").iterdir())
    assert len(names) == 4 and names[0].startswith("best1_") and names[-1].startswith("worst1_")
