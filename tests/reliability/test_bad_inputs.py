"""Malformed input at every entry point: one-line error naming the input, exit code 1, no partial output.

Entry points: the dataset reader (``spaformer evaluate --predictor gt DATA``, ``open_dataset``), part
files and orders of ``spaformer assemble``, checkpoints, configs of ``spaformer train``, and the mesh /
SPAFormer-HDF5 / DGL importers. docs/reliability.md lists every input with the message it gives.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reliability.conftest import TINY_MODEL, assert_nothing_left, assert_one_line_error
from spaformer.data.store import DatasetFormatError, open_dataset

# ----------------------------------------------------------------------------------------------------
# Dataset readers


def _npy_rewrite(name: str, fn):
    def corrupt(d: Path) -> None:
        arr = np.load(d / name)
        np.save(d / name, fn(np.array(arr)))
    return corrupt


def _meta_edit(**kv):
    def corrupt(d: Path) -> None:
        meta = json.loads((d / "meta.json").read_text())
        meta.update(kv)
        (d / "meta.json").write_text(json.dumps(meta))
    return corrupt


def _truncate(name: str):
    def corrupt(d: Path) -> None:
        data = (d / name).read_bytes()
        (d / name).write_bytes(data[: len(data) // 2])
    return corrupt


def _set(arr: np.ndarray, idx, value) -> np.ndarray:
    arr[idx] = value
    return arr


DATASET_CASES = {
    # name: (corruption, fragments of the message)
    "newer_version": (_meta_edit(version=2), ["dataset format version 2", "needs a newer spaformer"]),
    "other_format": (_meta_edit(format="something-else"), ["meta.json", "not a spaformer-assembly dataset"]),
    "meta_not_json": (lambda d: (d / "meta.json").write_text("{oops"), ["meta.json", "not valid JSON"]),
    "negative_count": (_meta_edit(num_shapes=-1), ["'num_shapes' must be a non-negative integer"]),
    "truncated_points": (_truncate("points.npy"), ["points.npy", "unreadable or truncated array"]),
    "points_float64": (_npy_rewrite("points.npy", lambda a: a.astype(np.float64)),
                       ["points.npy", "dtype float64, expected float32"]),
    "poses_wrong_shape": (_npy_rewrite("poses.npy", lambda a: a[:, :6]), ["poses.npy", "shape", "expected"]),
    "missing_sym": (lambda d: (d / "sym.npy").unlink(), ["sym.npy", "missing"]),
    "offsets_decrease": (_npy_rewrite("part_offsets.npy", lambda a: _set(a, 1, a[2] + 1)),
                         ["part_offsets.npy", "offsets must start at 0, never decrease"]),
    "nan_points": (_npy_rewrite("points.npy", lambda a: _set(a, (slice(None), 0, 0), np.nan)),
                   ["points contain NaN or infinite values"]),
    "inf_pose": (_npy_rewrite("poses.npy", lambda a: _set(a, (slice(None), 0), np.inf)),
                 ["poses contain NaN or infinite values"]),
    "non_unit_quaternion": (_npy_rewrite("poses.npy", lambda a: _set(a, (slice(None), 3), 5.0)),
                            ["pose quaternions must have unit norm"]),
    "geo_id_out_of_range": (_npy_rewrite("geo_ids.npy", lambda a: _set(a, slice(None), 99)), ["geo_ids must lie in"]),
    "self_contact": (_npy_rewrite("contacts.npy", lambda a: _set(a, (slice(None), 1), a[:, 0])),
                     ["a contact pairs a part with itself"]),
    "split_unknown_id": (lambda d: (d / "splits" / "test.txt").write_text("no_such_shape\n"),
                         ["test.txt:1: unknown shape id 'no_such_shape'"]),
    "shapes_json_short": (lambda d: (d / "shapes.json").write_text("[]"), ["shapes.json", "expected a list of"]),
}


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_corrupt_dataset_is_refused_by_evaluate(tiny_dataset_dir, tmp_path, cli, case):
    corrupt, fragments = DATASET_CASES[case]
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    corrupt(data)
    out = tmp_path / "report"
    res = cli("evaluate", "--predictor", "gt", data, "--no-progress", "--out", out)
    assert_one_line_error(res, "evaluate", *fragments)
    assert_nothing_left(out)


@pytest.mark.parametrize("case", ["nan_points", "geo_id_out_of_range", "truncated_points", "newer_version"])
def test_corrupt_dataset_raises_dataset_format_error_from_the_api(tiny_dataset_dir, tmp_path, case):
    corrupt, fragments = DATASET_CASES[case]
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    corrupt(data)
    with pytest.raises(DatasetFormatError, match=str(data).replace("/", "\\/").replace(".", "\\.")) as e:
        store = open_dataset(data)
        [store[i] for i in range(len(store))]
    assert fragments[0] in str(e.value)


def test_missing_dataset_is_named(tmp_path, cli):
    res = cli("evaluate", "--predictor", "gt", tmp_path / "nowhere", "--no-progress")
    assert_one_line_error(res, "evaluate", "nowhere", "not a dataset directory")


# ----------------------------------------------------------------------------------------------------
# spaformer assemble: part files and orders


def _box_cloud(center: float) -> np.ndarray:
    g = np.linspace(-0.5, 0.5, 4)
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) * (1.0, 0.3, 0.6) + center


def _two_parts(tmp_path: Path) -> list[Path]:
    paths = []
    for i in range(2):
        p = tmp_path / "parts" / f"p{i}.npy"
        p.parent.mkdir(exist_ok=True)
        np.save(p, _box_cloud(i * 1.2))
        paths.append(p)
    return paths


def _bad_npy(arr) -> callable:
    def make(path: Path) -> Path:
        np.save(path, arr)
        return path
    return make


def _bad_bytes(text: bytes):
    def make(path: Path) -> Path:
        path.write_bytes(text)
        return path
    return make


def _truncated_npy(path: Path) -> Path:
    np.save(path, _box_cloud(0.0))
    data = path.read_bytes()
    path.write_bytes(data[:100])
    return path


def _line(n: int) -> np.ndarray:
    return np.outer(np.linspace(0, 1, n), [1.0, 2.0, 3.0])


ZERO_AREA_OBJ = b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"

PART_CASES = {
    # name: (file name, writer, fragments)
    "nan_coordinates": ("bad.npy", _bad_npy(np.where(np.eye(64, 3) > 0, np.nan, _box_cloud(0))),
                        ["bad.npy", "contains NaN or infinite coordinates"]),
    "inf_coordinates": ("bad.npy", _bad_npy(np.where(np.eye(64, 3) > 0, np.inf, _box_cloud(0))),
                        ["bad.npy", "contains NaN or infinite coordinates"]),
    "empty_part": ("bad.npy", _bad_npy(np.zeros((0, 3))), ["bad.npy", "no points"]),
    "one_repeated_point": ("bad.npy", _bad_npy(np.ones((50, 3))), ["bad.npy"]),
    "collinear_part": ("bad.npy", _bad_npy(_line(40)), ["bad.npy", "collinear"]),
    "wrong_shape": ("bad.npy", _bad_npy(np.zeros((10, 2))), ["bad.npy", "expected shape (N, 3), got (10, 2)"]),
    "wrong_dtype": ("bad.npy", _bad_npy(np.array([["a", "b", "c"]] * 4)), ["bad.npy", "expected real numbers"]),
    "object_array": ("bad.npy", _bad_npy(np.array([None, 1, "x"], dtype=object)), ["bad.npy"]),
    "truncated_npy": ("bad.npy", _truncated_npy, ["bad.npy", "not a readable .npy point cloud"]),
    "zero_area_mesh": ("bad.obj", _bad_bytes(ZERO_AREA_OBJ), ["bad.obj"]),
    "text_garbage_xyz": ("bad.xyz", _bad_bytes(b"1 2 three\n"), ["bad.xyz", "not a readable .xyz point cloud"]),
    "unknown_extension": ("bad.txt", _bad_bytes(b"1 2 3\n"), ["bad.txt", "unknown part format '.txt'"]),
}


@pytest.mark.parametrize("case", sorted(PART_CASES))
def test_bad_part_file_is_refused_by_assemble(trained_run, tmp_path, cli, case):
    name, make, fragments = PART_CASES[case]
    good = _two_parts(tmp_path)
    bad = make(tmp_path / "parts" / name)
    out = tmp_path / "out"
    res = cli("assemble", trained_run, good[0], bad, good[1], "--out", out)
    assert_one_line_error(res, "assemble", *fragments)
    assert_nothing_left(out)


def test_planar_part_is_valid(trained_run, tmp_path, cli):
    g = np.linspace(-0.5, 0.5, 6)
    plane = np.stack([*np.meshgrid(g, g, indexing="ij"), np.zeros((6, 6))], axis=-1).reshape(-1, 3)
    good = _two_parts(tmp_path)
    np.save(tmp_path / "parts" / "plane.npy", plane)
    out = tmp_path / "out"
    res = cli("assemble", trained_run, good[0], tmp_path / "parts" / "plane.npy", good[1], "--out", out)
    assert res.code == 0, res.err
    poses = json.loads((out / "poses.json").read_text())
    assert len(poses["parts"]) == 3


ORDER_CASES = {
    "repeats_a_part": ("0,0", ["--order: part 0 appears more than once"]),
    "skips_a_part": ("0,2", ["--order: part index 2 is out of range [0, 1]"]),
    "too_short": ("1", ["--order: has 1 entries for 2 parts"]),
    "not_numbers": ("a,b", ["--order:", "part indices like 3,1,0,2"]),
    "negative_index": ("-1,0", ["--order: part index -1 is out of range"]),
}


@pytest.mark.parametrize("case", sorted(ORDER_CASES))
def test_bad_order_is_refused_by_assemble(trained_run, tmp_path, cli, case):
    order, fragments = ORDER_CASES[case]
    parts = _two_parts(tmp_path)
    out = tmp_path / "out"
    res = cli("assemble", trained_run, *parts, f"--order={order}", "--out", out)
    assert_one_line_error(res, "assemble", *fragments)
    assert_nothing_left(out)


def test_order_file_with_a_path_is_refused(trained_run, tmp_path, cli):
    parts = _two_parts(tmp_path)
    order_file = tmp_path / "order.txt"
    order_file.write_text("../p0.npy 1\n")
    out = tmp_path / "out"
    res = cli("assemble", trained_run, *parts, "--order-file", order_file, "--out", out)
    assert_one_line_error(res, "assemble", "order.txt", "expected part indices")
    assert_nothing_left(out)


def test_more_parts_than_the_model_limit(trained_run, tmp_path, cli):
    files = []
    for i in range(21):
        files.append(tmp_path / f"p{i}.npy")
        np.save(files[-1], _box_cloud(float(i)))
    out = tmp_path / "out"
    res = cli("assemble", trained_run, *files, "--out", out)
    assert_one_line_error(res, "assemble", "21 parts given", "at most 20")
    assert_nothing_left(out)


def test_out_over_an_existing_directory_is_refused_and_kept(trained_run, tmp_path, cli):
    parts = _two_parts(tmp_path)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("mine")
    res = cli("assemble", trained_run, *parts, "--out", tmp_path / "old")
    assert_one_line_error(res, "assemble", "old: already exists (pass --overwrite to replace it)")
    assert (tmp_path / "old" / "keep.txt").read_text() == "mine"


def test_out_that_holds_the_input_parts_is_refused_even_with_overwrite(trained_run, tmp_path, cli):
    parts = _two_parts(tmp_path)
    res = cli("assemble", trained_run, *parts, "--out", tmp_path / "parts", "--overwrite")
    assert_one_line_error(res, "assemble", "writing there would delete the input")
    assert all(p.is_file() for p in parts)


# ----------------------------------------------------------------------------------------------------
# Checkpoints


def _edit_json(path: Path, fn) -> None:
    meta = json.loads(path.read_text())
    fn(meta)
    path.write_text(json.dumps(meta))


def _other_model(meta: dict) -> None:
    meta["model"]["name"] = "lstm"


def _other_width(meta: dict) -> None:
    meta["model"]["config"]["d_model"] = 64


def _unknown_option(meta: dict) -> None:
    meta["model"]["config"]["no_such_option"] = 1


CHECKPOINT_CASES = {
    "newer_version": (lambda c: _edit_json(c / "checkpoint.json", lambda m: m.update(version=99)),
                      ["checkpoint format version 99"]),
    "other_format": (lambda c: _edit_json(c / "checkpoint.json", lambda m: m.update(format="x")),
                     ["not a spaformer-checkpoint"]),
    "other_model": (lambda c: _edit_json(c / "checkpoint.json", _other_model),
                    ["its model config does not fit this spaformer", "model 'lstm' has no option"]),
    "other_width": (lambda c: _edit_json(c / "checkpoint.json", _other_width),
                    ["weights do not fit model 'spaformer'", "size mismatch"]),
    "unknown_model_option": (lambda c: _edit_json(c / "checkpoint.json", _unknown_option),
                             ["its model config does not fit this spaformer"]),
    "truncated_weights": (lambda c: _truncate("model.safetensors")(c), ["model.safetensors",
                                                                       "unreadable or truncated"]),
    "missing_weights": (lambda c: (c / "model.safetensors").unlink(), ["model.safetensors: missing"]),
    "json_garbage": (lambda c: (c / "checkpoint.json").write_text("not json"), ["not valid JSON"]),
}


def _corrupt_all_checkpoints(run: Path, fn) -> None:
    for c in (run / "checkpoints").iterdir():
        if (c / "checkpoint.json").is_file():
            fn(c)


@pytest.mark.parametrize("case", sorted(CHECKPOINT_CASES))
def test_bad_checkpoint_is_refused_by_evaluate_and_assemble(run_copy, tiny_dataset_dir, tmp_path, cli, case):
    corrupt, fragments = CHECKPOINT_CASES[case]
    _corrupt_all_checkpoints(run_copy, corrupt)
    out = tmp_path / "report"
    res = cli("evaluate", run_copy, tiny_dataset_dir, "--no-progress", "--device", "cpu", "--out", out)
    assert_one_line_error(res, "evaluate", *fragments)
    assert_nothing_left(out)
    parts = _two_parts(tmp_path)
    res = cli("assemble", run_copy, *parts, "--out", tmp_path / "asm")
    assert_one_line_error(res, "assemble", *fragments)
    assert_nothing_left(tmp_path / "asm")


# ----------------------------------------------------------------------------------------------------
# Configs (spaformer train)

CONFIG_CASES = {
    "unknown_key": (["train.epochz=1"], ["unknown config key train.epochz", "epochs"]),
    "unknown_section": (["trian.epochs=1"], ["unknown config section 'trian'"]),
    "mistyped_value": (["train.epochs=many"], ["train.epochs: expected an integer, got 'many'"]),
    "negative_lr": (["optim.lr=-0.001"], ["optim.lr must be a finite number > 0, got -0.001"]),
    "infinite_lr": (["optim.lr=inf"], ["optim.lr must be a finite number > 0, got inf"]),
    "bad_order_pattern": (["data.order=sideways"], ["data.order: unknown order pattern 'sideways'"]),
    "unknown_model_option": (["model.widthh=3"], ["model:"]),
    "override_without_key": (["=3"], ["override '=3'"]),
}


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_bad_config_is_refused_before_any_output(tiny_dataset_dir, tmp_path, cli, case):
    overrides, fragments = CONFIG_CASES[case]
    run = tmp_path / "run"
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", f"train.out_dir={run}", *overrides)
    assert_one_line_error(res, "train", *fragments)
    assert_nothing_left(run)


def test_bad_yaml_file_is_named(tmp_path, cli):
    cfg = tmp_path / "exp.yaml"
    cfg.write_text("train: {epochs: [1\n")
    res = cli("train", cfg)
    assert_one_line_error(res, "train", "exp.yaml", "not valid YAML (line 2, column 1: expected ',' or ']'")


def test_training_on_a_newer_dataset_is_refused(tiny_dataset_dir, tmp_path, cli):
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    _meta_edit(version=2)(data)
    run = tmp_path / "run"
    res = cli("train", "quickstart", f"data.path={data}", f"train.out_dir={run}", "train.progress=false",
              *TINY_MODEL)
    assert_one_line_error(res, "train", "dataset format version 2")
    assert_nothing_left(run)  # else the next start would find a run directory with no checkpoint in it


# ----------------------------------------------------------------------------------------------------
# Importers


def _obj(path: Path, verts: np.ndarray) -> None:
    faces = [(1, 2, 3), (1, 3, 4), (1, 2, 4), (2, 3, 4)]
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


TETRA = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)


def _mesh_object(root: Path, n_parts: int = 2) -> Path:
    obj = root / "chair" / "c0"
    obj.mkdir(parents=True)
    for i in range(n_parts):
        _obj(obj / f"{i}_part.obj", TETRA + i)
    return obj


MESH_CASES = {
    "nan_vertex": (lambda o: _obj(o / "0_part.obj", np.where(np.eye(4, 3) > 0, np.nan, TETRA)),
                   [], ["0_part.obj"]),
    "zero_area_mesh": (lambda o: (o / "0_part.obj").write_bytes(ZERO_AREA_OBJ), [], ["0_part.obj"]),
    "too_many_parts": (lambda o: None, ["--max-parts", "1"], ["has 2 part files, more than the limit of 1"]),
    "order_with_path": (lambda o: (o / "order.txt").write_text("../1_part 0\n"), [],
                        ["order.txt", "'../1_part' is neither a part file of the folder nor a part index"]),
    "order_repeats": (lambda o: (o / "order.txt").write_text("0 0\n"), [], ["order.txt"]),
    "order_skips": (lambda o: (o / "order.txt").write_text("0\n"), [], ["order.txt"]),
}


@pytest.mark.parametrize("case", sorted(MESH_CASES))
def test_bad_mesh_folder_is_refused(tmp_path, cli, case):
    corrupt, flags, fragments = MESH_CASES[case]
    corrupt(_mesh_object(tmp_path / "meshes"))
    out = tmp_path / "ds"
    res = cli("data", "meshes", tmp_path / "meshes", "--out", out, "--points", "16", "--workers", "1",
              "--no-progress", *flags)
    assert_one_line_error(res, "data", *fragments)
    assert_nothing_left(out)


def test_importer_out_over_its_own_input_is_refused(tmp_path, cli):
    _mesh_object(tmp_path / "meshes")
    res = cli("data", "meshes", tmp_path / "meshes", "--out", tmp_path / "meshes", "--overwrite",
              "--points", "16", "--workers", "1", "--no-progress")
    assert_one_line_error(res, "data", "writing there would delete the input")
    assert (tmp_path / "meshes" / "chair" / "c0" / "0_part.obj").is_file()


def test_spaformer_h5_that_is_not_hdf5(tmp_path, cli):
    h5 = tmp_path / "shapes_all.hdf5"
    h5.write_bytes(b"not an hdf5 file")
    out = tmp_path / "ds"
    (tmp_path / "splits").mkdir()
    for split in ("train", "val", "test"):
        np.save(tmp_path / "splits" / f"Chair.{split}.npy", np.array([f"{split}_0"]))
    np.save(tmp_path / "index_2_shape_ids.npy", np.array(["train_0", "val_0", "test_0"]))
    res = cli("data", "import-spaformer", h5, "--splits", tmp_path / "splits", "--out", out, "--no-progress")
    assert_one_line_error(res, "data", "shapes_all.hdf5")
    assert_nothing_left(out)


def test_dgl_root_that_does_not_exist(tmp_path, cli):
    out = tmp_path / "ds"
    res = cli("data", "import-dgl", tmp_path / "nowhere", "--out", out, "--no-progress")
    assert_one_line_error(res, "data", "nowhere")
    assert_nothing_left(out)


# ----------------------------------------------------------------------------------------------------
# A real process: the exit code and stderr a shell sees


def test_real_subprocess_reports_one_line_and_exit_code_1(tiny_dataset_dir, tmp_path):
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    _meta_edit(version=2)(data)
    proc = subprocess.run([sys.executable, "-m", "spaformer", "evaluate", "--predictor", "gt", str(data),
                           "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    err = proc.stderr.strip()
    assert err.startswith("spaformer evaluate: error:") and "\n" not in err and "version 2" in err
    assert_nothing_left(tmp_path / "r")
