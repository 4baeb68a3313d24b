"""``spaformer demo``: the built-in objects, one object end to end with the shipped weights, errors."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from spaformer.cli import main
from spaformer.cli.demo import demo_objects, run_object
from spaformer.engine.assemble import load
from spaformer.engine.weights import DEFAULT_WEIGHTS


def test_demo_objects_are_complete():
    objects = demo_objects()
    assert {o.kind for o in objects} == {"synthetic", "furniture"}
    for o in objects:
        assert all((o.folder / f).is_file() for f in o.parts)
        assert sorted(o.order().tolist()) == list(range(len(o.parts)))
    root = resources.files("spaformer").joinpath("assets/demo")
    assert (root / "ATTRIBUTION.md").is_file() and "MIT License" in (root / "LICENSE.furniture").read_text()


def test_demo_runs_one_object(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--objects", "synthetic_lamp_1"]) == 0
    stdout = capsys.readouterr().out
    assert "synthetic_lamp_1" in stdout and f"index: {(out / 'index.html').resolve()}" in stdout
    index = (out / "index.html").read_text()
    assert "synthetic_lamp_1/viewer.html" in index
    poses = json.loads((out / "synthetic_lamp_1" / "poses.json").read_text())
    assert poses["checkpoint"].endswith(DEFAULT_WEIGHTS) and poses["part_accuracy"] is not None
    assert len(list((out / "inputs" / "synthetic_lamp_1").glob("*.ply"))) == len(poses["parts"])
    assert main(["demo", "--out", str(out), "--objects", "synthetic_lamp_1"]) == 1  # exists
    assert "already exists" in capsys.readouterr().err


def test_moved_parts_give_the_same_prediction(tmp_path):
    obj = next(o for o in demo_objects() if o.name == "synthetic_table_1")
    asm = load(DEFAULT_WEIGHTS)  # reads 256 of the 1,000 sampled points: the subset must not depend on the pose
    assert asm.inputs.points is not None and asm.inputs.points < asm.n_points
    row = run_object(asm, obj, tmp_path, seed=3)
    assert row.max_translation_gap < 1e-4 and row.max_rotation_gap_deg < 0.01
    # the moved files are really moved: their points differ from the given pose by far more
    given = row.result.gt_assembled
    assert np.abs(row.result.input_points - given).max() > 0.1


def test_unknown_weights_and_objects_are_one_line_errors(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "a"), "--weights", "nope"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope" in err and "quickstart" in err
    assert main(["demo", "--out", str(tmp_path / "b"), "--objects", "sofa"]) == 1
    assert "unknown demo object 'sofa'" in capsys.readouterr().err


def test_demo_writes_under_runs_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--objects", "synthetic_lamp_1", "--device", "cpu"]) == 0
    assert (tmp_path / "runs" / "demo" / "index.html").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]  # nothing else left in the cwd
    assert f"index: {(tmp_path / 'runs' / 'demo' / 'index.html').resolve()}" in capsys.readouterr().out
