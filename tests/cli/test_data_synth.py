"""``spaformer data synth | info | show | sheet``: outputs and one-line errors naming the input."""

from __future__ import annotations

import json
import os

import matplotlib.image as mpimg
import numpy as np
import pytest

from spaformer.cli import main

SMALL = ["--preset", "tiny", "--categories", "Chair,Mug", "--shapes", "4", "--points", "32", "--workers", "1"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "ds"
    assert main(["data", "synth", *SMALL, "--out", str(out), "--quiet"]) == 0
    return out


def _error(capsys, argv) -> str:
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, f"not one line: {err!r}"
    return err


def test_synth_builds_and_prints_statistics(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["data", "synth", *SMALL, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}: 4 shapes" in text
    assert "Chair" in text and "Mug" in text and "geometric groups" in text
    meta = json.loads((out / "meta.json").read_text())
    assert (
        meta["num_shapes"] == 4 and meta["points_per_part"] == 32 and meta["categories"] == ["Chair", "Mug"]
    )


def test_synth_stretch_is_recorded_and_checked(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["data", "synth", *SMALL, "--stretch", "0.4", "--out", str(out)]) == 0
    assert "32 points per part, stretched by up to x1.49 per axis)" in capsys.readouterr().out  # e^0.4
    assert json.loads((out / "meta.json").read_text())["source"]["config"]["stretch"] == 0.4
    err = _error(capsys, ["data", "synth", *SMALL, "--stretch", "1.5", "--out", str(tmp_path / "bad")])
    assert "stretch must be in [0, 1.0]" in err and "1.5" in err
    assert not (tmp_path / "bad").exists()


def test_info(dataset, capsys):
    assert main(["data", "info", str(dataset)]) == 0
    text = capsys.readouterr().out
    assert "4 shapes" in text and "parts per shape" in text and "contacts:" in text


def test_show_writes_png(dataset, tmp_path, capsys):
    out = tmp_path / "one.png"
    assert (
        main(
            [
                "data",
                "show",
                str(dataset),
                "--shape",
                "chair_000001",
                "--out",
                str(out),
                "--views",
                "20,-60;20,30",
            ]
        )
        == 0
    )
    assert "chair_000001 (Chair" in capsys.readouterr().out
    img = mpimg.imread(out)
    assert img.shape[:2] == (320, 640) and (img[..., :3].min(axis=2) < 0.9).mean() > 0.005
    assert main(["data", "show", str(dataset), "--shape", "-1", "--out", str(tmp_path / "last.png")]) == 0


def test_sheet_writes_png(dataset, tmp_path, capsys):
    out = tmp_path / "sheet.png"
    assert (
        main(["data", "sheet", str(dataset), "--out", str(out), "--per-category", "2", "--columns", "2"]) == 0
    )
    assert "4 shapes of 2 categories" in capsys.readouterr().out
    assert mpimg.imread(out).shape[:2] == (440, 440)


def test_unknown_preset(tmp_path, capsys):
    err = _error(capsys, ["data", "synth", "--preset", "huge", "--out", str(tmp_path / "x")])
    assert "unknown preset 'huge'" in err and "tiny" in err


def test_unknown_category(tmp_path, capsys):
    err = _error(
        capsys,
        ["data", "synth", "--preset", "tiny", "--categories", "Chair,Sofa", "--out", str(tmp_path / "x")],
    )
    assert "unknown category 'Sofa'" in err


def test_existing_output_needs_overwrite(dataset, tmp_path, capsys):
    out = tmp_path / "d"
    out.mkdir()
    err = _error(capsys, ["data", "synth", *SMALL, "--out", str(out), "--quiet"])
    assert str(out) in err and "--overwrite" in err
    assert main(["data", "synth", *SMALL, "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert (out / "meta.json").is_file()


def test_output_that_cannot_be_created(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    err = _error(capsys, ["data", "synth", *SMALL, "--out", str(blocker / "ds"), "--quiet"])
    assert str(blocker / "ds") in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only directories")
def test_read_only_parent(tmp_path, capsys):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        err = _error(capsys, ["data", "synth", *SMALL, "--out", str(parent / "ds"), "--quiet"])
        assert "not writable" in err
    finally:
        parent.chmod(0o700)


def _copy(src, dst):
    dst.mkdir()
    for p in src.rglob("*"):
        target = dst / p.relative_to(src)
        if p.is_dir():
            target.mkdir(exist_ok=True)
        else:
            target.write_bytes(p.read_bytes())
    return dst


def test_other_version_is_one_line(dataset, tmp_path, capsys):
    d = _copy(dataset, tmp_path / "v")
    meta = json.loads((d / "meta.json").read_text())
    meta["version"] = 99
    (d / "meta.json").write_text(json.dumps(meta))
    err = _error(capsys, ["data", "info", str(d)])
    assert "version 99" in err and str(d) in err


def test_truncated_array_is_one_line(dataset, tmp_path, capsys):
    d = _copy(dataset, tmp_path / "t")
    path = d / "points.npy"
    os.truncate(path, path.stat().st_size // 2)
    err = _error(capsys, ["data", "show", str(d), "--shape", "0", "--out", str(tmp_path / "x.png")])
    assert "points.npy" in err and "truncated" in err


def test_show_errors(dataset, tmp_path, capsys):
    err = _error(
        capsys, ["data", "show", str(dataset), "--shape", "sofa_000001", "--out", str(tmp_path / "x.png")]
    )
    assert "sofa_000001" in err
    err = _error(capsys, ["data", "show", str(dataset), "--shape", "17", "--out", str(tmp_path / "x.png")])
    assert "out of range" in err
    err = _error(
        capsys,
        ["data", "show", str(dataset), "--shape", "0", "--views", "20", "--out", str(tmp_path / "x.png")],
    )
    assert "'20'" in err
    err = _error(capsys, ["data", "info", str(tmp_path / "missing")])
    assert "missing" in err


def test_sheet_unknown_category(dataset, tmp_path, capsys):
    err = _error(
        capsys, ["data", "sheet", str(dataset), "--out", str(tmp_path / "s.png"), "--categories", "Lamp"]
    )
    assert "no shapes of category 'Lamp'" in err


def test_dataset_points_are_finite(dataset):
    from spaformer.data.store import open_dataset

    store = open_dataset(dataset)
    assert np.isfinite(np.asarray(store.points)).all()
