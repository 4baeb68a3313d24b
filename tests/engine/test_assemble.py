"""``spaformer assemble`` and ``spaformer.load(...).assemble``: frames, invariance, files, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

import spaformer
from spaformer.cli import main
from spaformer.engine.assemble import read_part
from spaformer.engine.checkpoint import CheckpointError, model_meta, save_checkpoint
from spaformer.geometry.rotation import quat_to_matrix, random_quaternions
from spaformer.models.registry import build_model, make_model_config

N = 32
MAX_PARTS = 6


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """An untrained, seeded tiny SPAFormer (the tests check frames and plumbing, not accuracy)."""
    torch.manual_seed(0)
    fields = {"max_parts": MAX_PARTS, "pointnet_widths": [8, 16], "feature_dim": 16, "d_model": 16,
              "num_layers": 1, "num_heads": 2, "ffn_dim": 32}
    cfg = make_model_config("spaformer", fields)
    model = build_model("spaformer", cfg)
    path = tmp_path_factory.mktemp("ckpt") / "ck"
    return save_checkpoint(path, model, {"model": model_meta("spaformer", cfg), "epoch": 0,
                                         "data": {"points_per_part": N}})


def skewed_parts(rng: np.random.Generator, p: int = 3) -> list[np.ndarray]:
    """P point clouds with distinct extents and skewed spreads (unambiguous canonical frames)."""
    parts = []
    for i in range(p):
        pts = rng.exponential(1.0, (N, 3)) * np.array([1.0, 0.5, 0.25]) * (1 + 0.3 * i)
        parts.append(pts + np.array([i * 1.5, 0.2 * i, 0.0]))
    return parts


def random_rigid(rng: np.random.Generator, pts: np.ndarray) -> np.ndarray:
    q = random_quaternions(1, torch.Generator().manual_seed(int(rng.integers(1 << 30))), torch.float64)
    r = quat_to_matrix(q)[0].numpy()
    return pts @ r.T + rng.normal(0, 3, 3)


def test_random_pose_and_scale_give_the_same_assembly(checkpoint):
    rng = np.random.default_rng(1)
    parts = skewed_parts(rng)
    k = 3.7
    moved = [k * random_rigid(rng, p) for p in parts]
    asm = spaformer.load(checkpoint)
    a = asm.assemble(parts, order=[2, 0, 1])
    b = asm.assemble(moved, order=[2, 0, 1])
    # Same canonical inputs -> same normalised prediction; the output frame scales with the input.
    np.testing.assert_allclose(a.record.points, b.record.points, atol=1e-4)
    np.testing.assert_allclose(a.pred_poses, b.pred_poses, atol=1e-4)
    np.testing.assert_allclose(a.assembled * k, b.assembled, atol=1e-3 * k)


def test_transforms_map_input_points_onto_the_assembled_points(checkpoint):
    rng = np.random.default_rng(2)
    moved = [2.0 * random_rigid(rng, p) for p in skewed_parts(rng, 4)]
    res = spaformer.load(checkpoint).assemble(moved)
    assert res.order.tolist() == [0, 1, 2, 3] and res.order_source.startswith("input order")
    for i in range(4):
        t = res.transforms[i]
        np.testing.assert_allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-6)  # rigid, no scale
        np.testing.assert_allclose(np.linalg.det(t[:3, :3]), 1.0, atol=1e-6)
        mapped = res.input_points[i] @ t[:3, :3].T + t[:3, 3]
        np.testing.assert_allclose(mapped, res.assembled[i], atol=1e-4)


def test_ground_truth_scores_each_part(checkpoint):
    res = spaformer.load(checkpoint).assemble(skewed_parts(np.random.default_rng(3)), ground_truth=True)
    assert res.part_errors is not None and res.part_errors.shape == (3,)
    assert (res.part_errors >= 0).all() and res.gt_assembled.shape == res.assembled.shape
    # the GT output frame is the input's frame moved by -center: its parts' shapes are the inputs'
    parts = skewed_parts(np.random.default_rng(3))
    np.testing.assert_allclose(res.gt_assembled[0] + res.record.center, parts[0], atol=1e-4)


def test_bad_inputs_are_clear_errors(checkpoint, tmp_path):
    asm = spaformer.load(checkpoint)
    parts = skewed_parts(np.random.default_rng(4))
    with pytest.raises(ValueError, match="appears more than once"):
        asm.assemble(parts, order=[0, 0, 1])
    with pytest.raises(ValueError, match="has 2 entries for 3 parts"):
        asm.assemble(parts, order=[0, 1])
    with pytest.raises(ValueError, match=f"at most {MAX_PARTS}"):
        asm.assemble(parts * 3)
    with pytest.raises(ValueError, match="collinear"):
        asm.assemble([parts[0], np.outer(np.arange(N), [1.0, 2.0, 3.0])])
    (tmp_path / "x.dwg").write_text("nope")
    with pytest.raises(ValueError, match="unknown part format '.dwg'"):
        asm.assemble([tmp_path / "x.dwg"])
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(ValueError, match="empty"):
        asm.assemble([empty, parts[0]])
    bad = tmp_path / "bad_ck"
    bad.mkdir()
    (bad / "checkpoint.json").write_text(json.dumps({"format": "spaformer-checkpoint", "version": 99}))
    with pytest.raises(CheckpointError, match="version 99"):
        spaformer.load(bad)


def write_part_files(tmp_path: Path) -> list[str]:
    """Two box meshes (OBJ, STL, randomly moved) and a point cloud (.npy) of a third box."""
    rng = np.random.default_rng(5)
    files = []
    for i, (size, ext) in enumerate((((1.0, 0.1, 0.6), "obj"), ((0.1, 0.5, 0.1), "stl"))):
        m = trimesh.creation.box(size)
        m.apply_translation((0.3 * i, 0.1, 0))
        m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        f = tmp_path / f"p{i}.{ext}"
        m.export(f)
        files.append(str(f))
    cloud = trimesh.creation.box((0.1, 0.5, 0.1)).sample(200, seed=1) + np.array([0.4, -0.3, 0.2])
    np.save(tmp_path / "p2.npy", cloud)
    return files + [str(tmp_path / "p2.npy")]


def test_cli_writes_every_file_atomically(checkpoint, tmp_path, capsys):
    files = write_part_files(tmp_path)
    out = tmp_path / "out"
    assert main(["assemble", str(checkpoint), *files, "--out", str(out), "--order", "1,0,2"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"poses.json", "assembled.ply", "assembled.png", "steps.png", "viewer.html", "parts",
                     ".spaformer-output.json"}  # the marker: spaformer.safety; parts/: the two mesh parts
    assert len(list((out / "parts").iterdir())) == 2
    poses = json.loads((out / "poses.json").read_text())
    assert [p["step"] for p in poses["parts"]] == [1, 0, 2] and poses["order"] == [1, 0, 2]
    assert [p["file"] for p in poses["parts"]] == files
    assert len(trimesh.load(out / "assembled.ply").vertices) == 3 * N
    # a second run into the same dir is refused, and leaves it as it was
    assert main(["assemble", str(checkpoint), *files, "--out", str(out)]) == 1
    assert "already exists" in capsys.readouterr().err
    # without an order the input order is used and said so; meshes only -> a GLB too
    out2 = tmp_path / "out2"
    assert main(["assemble", str(checkpoint), *files[:2], "--out", str(out2)]) == 0
    printed = capsys.readouterr().out
    assert "order (input order (default)): 0,1" in printed
    assert "no order predictor" in printed and "'diagonal' orders" in printed  # the one-line warning
    glb = trimesh.load(out2 / "assembled.glb")
    assert len(glb.geometry) == 2


def test_cli_bad_order_leaves_no_output(checkpoint, tmp_path, capsys):
    files = write_part_files(tmp_path)
    out = tmp_path / "out"
    assert main(["assemble", str(checkpoint), *files, "--out", str(out), "--order", "0,1,5"]) == 1
    err = capsys.readouterr().err
    assert "--order: part index 5 is out of range [0, 2]" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not (tmp_path / "out.tmp").exists()


def test_point_cloud_files_are_read_as_clouds_and_meshes_as_meshes(tmp_path):
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]])
    np.savetxt(tmp_path / "a.xyz", np.concatenate([pts, np.ones((4, 3))], axis=1))  # x y z + normals
    trimesh.PointCloud(pts).export(tmp_path / "b.ply")
    trimesh.creation.box((1, 2, 3)).export(tmp_path / "c.ply")
    for name in ("a.xyz", "b.ply"):
        part = read_part(tmp_path / name)
        assert part.mesh is None and np.allclose(part.cloud, pts), name
    mesh = read_part(tmp_path / "c.ply")
    assert mesh.cloud is None and mesh.mesh[1].shape == (12, 3)
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="obj.npy: not a readable .npy"):
        read_part(tmp_path / "obj.npy")
