"""``spaformer assemble`` outputs: GLB nodes named after the parts, each mesh part in its predicted pose
under ``parts/``, titles naming the object, steps counted from 0 as in poses.json."""

from __future__ import annotations

import json
import re

import numpy as np
import trimesh

from spaformer.cli import main


def _boxes(folder, names):
    """Box meshes (a top and legs of a small table) saved as ``names`` in ``folder``; their vertices."""
    folder.mkdir()
    specs = [((0, 0.7, 0), (1.0, 0.06, 0.6)), ((0.45, 0.35, 0.25), (0.06, 0.7, 0.06)),
             ((-0.45, 0.35, -0.25), (0.06, 0.7, 0.06))]
    files, verts = [], []
    for name, (center, extents) in zip(names, specs, strict=False):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(center)
        box.export(folder / name)
        files.append(str(folder / name))
        verts.append(np.asarray(trimesh.load(folder / name, force="mesh").vertices))
    return files, verts


def test_glb_nodes_carry_the_part_names_and_parts_are_written_posed(tmp_path):
    files, verts = _boxes(tmp_path / "in", ["top.obj", "leg.stl", "leg.obj"])
    out = tmp_path / "table"
    assert main(["assemble", "quickstart", *files, "--out", str(out), "--device", "cpu", "--gt"]) == 0
    scene = trimesh.load(out / "assembled.glb", force="scene")
    assert sorted(scene.graph.nodes_geometry) == ["leg", "leg_2", "top"] and sorted(scene.geometry) == \
        ["leg", "leg_2", "top"]
    assert sorted(p.name for p in (out / "parts").iterdir()) == ["leg.stl", "leg_2.obj", "top.obj"]
    poses = json.loads((out / "poses.json").read_text())
    for part, v, written in zip(poses["parts"], verts, ["top.obj", "leg.stl", "leg_2.obj"], strict=True):
        tf = np.asarray(part["transform"])
        got = np.asarray(trimesh.load(out / "parts" / written, force="mesh").vertices)
        want = v @ tf[:3, :3].T + tf[:3, 3]
        # the same corners (a format may store or merge them in another order)
        gaps = np.linalg.norm(got[:, None] - want[None], axis=-1)
        assert len(got) == len(want) and gaps.min(axis=1).max() < 1e-5 and gaps.min(axis=0).max() < 1e-5
    # titles name the object; steps count from 0 in poses.json and the viewer alike
    page = (out / "viewer.html").read_text()
    assert "<title>table: 3 parts, PA " in page
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', page, re.S).group(1))
    assert sorted(p["step"] for p in poses["parts"]) == [0, 1, 2]
    assert [p["step"] for p in data["parts"]] == [p["step"] for p in poses["parts"]]
    assert data["hasMesh"] is True and data["summary"].startswith("PA ")


def test_point_cloud_parts_get_no_parts_folder(tmp_path, hand):
    files = []
    for i, pts in enumerate(hand.table_parts()[:3]):
        files.append(str(tmp_path / f"p{i}.npy"))
        np.save(files[-1], pts.astype(np.float32))
    out = tmp_path / "clouds"
    assert main(["assemble", "quickstart", *files, "--out", str(out), "--device", "cpu"]) == 0
    assert not (out / "parts").exists() and not (out / "assembled.glb").exists()
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', (out / "viewer.html").read_text(),
                                re.S).group(1))
    assert data["hasMesh"] is False and data["hasGT"] is False


def test_checkpoint_is_optional_and_defaults_to_the_shipped_weights(tmp_path, hand, capsys):
    from spaformer.cli.assemble import split_checkpoint
    from spaformer.engine.weights import DEFAULT_WEIGHTS

    files = []
    for i, pts in enumerate(hand.table_parts()[:3]):
        files.append(str(tmp_path / f"p{i}.npy"))
        np.save(files[-1], pts.astype(np.float32))
    assert split_checkpoint(files) == (DEFAULT_WEIGHTS, files)
    assert split_checkpoint(["quickstart", *files]) == ("quickstart", files)
    assert split_checkpoint([str(tmp_path), *files]) == (str(tmp_path), files)  # a directory: a checkpoint
    assert split_checkpoint(["missing.obj", *files]) == (DEFAULT_WEIGHTS, ["missing.obj", *files])
    out = tmp_path / "default"
    assert main(["assemble", *files, "--out", str(out), "--device", "cpu"]) == 0
    assert json.loads((out / "poses.json").read_text())["checkpoint"].endswith(DEFAULT_WEIGHTS)
    assert main(["assemble", "quickstart", "--out", str(tmp_path / "none"), "--device", "cpu"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "no part files given after the checkpoint 'quickstart'" in err
    assert not (tmp_path / "none").exists()
