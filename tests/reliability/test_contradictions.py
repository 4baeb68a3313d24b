"""Issue 16, classes 7-9: errors that name the input and the real problem; inputs that are not
regular files; datasets that contradict themselves."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file, save_file

from spaformer.cli import main
from spaformer.data.record import InvalidAssemblyError
from spaformer.data.store import DatasetFormatError, open_dataset, write_dataset

from .conftest import assert_nothing_left, assert_one_line_error
from .test_bad_inputs import _mesh_object, _two_parts

# -- class 9: datasets that contradict themselves -------------------------------------------------


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def _edit_meta(ds: Path, fn) -> None:
    meta = json.loads((ds / "meta.json").read_text())
    fn(meta)
    (ds / "meta.json").write_text(json.dumps(meta))


DATASET_CASES = {
    "id_twice_in_a_split": (lambda d: _append(d / "splits" / "test.txt", "table_b\n"),
                            ["splits/test.txt:2: shape id 'table_b' is listed twice (first on line 1)"]),
    "category_not_in_meta": (lambda d: _edit_meta(d, lambda m: m.update(categories=["Box"])),
                             ["shapes.json: shape 'table_a' has category 'Table'", "meta.json's categories"]),
    "split_not_utf8": (lambda d: (d / "splits" / "test.txt").write_bytes(b"table_b\n\xff\xfe\n"),
                       ["splits/test.txt:2: not UTF-8 text (byte 0xff at offset 8)"]),
    "id_in_train_and_test": (lambda d: _append(d / "splits" / "train.txt", "table_b\n"),
                             ["splits/train.txt and ", "splits/test.txt both list shape id 'table_b'",
                              "in one of train, val, test only"]),
}


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_a_self_contradicting_dataset_is_refused_naming_the_file(trained_run, tiny_dataset_dir, tmp_path, cli,
                                                                  case):
    corrupt, fragments = DATASET_CASES[case]
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    corrupt(data)
    out = tmp_path / "report"
    res = cli("evaluate", trained_run, data, "--no-progress", "--device", "cpu", "--out", out)
    assert_one_line_error(res, "evaluate", *fragments)
    assert_nothing_left(out)


def test_a_shape_in_two_splits_is_refused_when_the_dataset_is_opened(tiny_dataset_dir, tiny_shapes, tmp_path):
    data = Path(shutil.copytree(tiny_dataset_dir, tmp_path / "data"))
    open_dataset(data)  # train: table_a, pair_a; val: far_a; test: table_b
    (data / "splits" / "test_small.txt").write_text("table_b\ntable_a\n")  # a user's subset: may overlap
    assert open_dataset(data).split("test_small").tolist() == [1, 0]  # shapes.json order: table_a, table_b, ...
    _append(data / "splits" / "val.txt", "pair_a\n")
    with pytest.raises(DatasetFormatError, match=r"splits/train.txt and .*splits/val.txt both list shape id "
                                                 r"'pair_a'"):
        open_dataset(data)
    with pytest.raises(InvalidAssemblyError, match="shape id 'pair_a' is in splits 'train' and 'test'"):
        write_dataset(tmp_path / "ds", tiny_shapes, {"train": ["pair_a"], "test": ["table_b", "pair_a"]})
    assert not (tmp_path / "ds").exists()


# -- class 7: a checkpoint's problem names the checkpoint -----------------------------------------

def test_nan_weights_name_the_checkpoint_file_and_tensor(run_copy, tiny_dataset_dir, tmp_path, cli):
    for name in ("best", "last"):
        weights = run_copy / "checkpoints" / name / "model.safetensors"
        state = load_file(str(weights))
        key = sorted(state)[0]
        state[key] = state[key] * float("nan")
        save_file(state, str(weights))  # same size: the checkpoint stays complete
    res = cli("evaluate", run_copy, tiny_dataset_dir, "--no-progress", "--device", "cpu", "--out", tmp_path / "r")
    assert_one_line_error(res, "evaluate", "checkpoints/best/model.safetensors", f"tensor {key!r}",
                          "NaN or infinite")


def test_an_unknown_order_pattern_names_the_checkpoint(run_copy, tiny_dataset_dir, tmp_path, cli):
    for name in ("best", "last"):
        meta_file = run_copy / "checkpoints" / name / "checkpoint.json"
        meta = json.loads(meta_file.read_text())
        meta["experiment"]["data"]["order"] = "sideways"
        meta_file.write_text(json.dumps(meta))
    res = cli("evaluate", run_copy, tiny_dataset_dir, "--no-progress", "--device", "cpu", "--out", tmp_path / "r")
    assert_one_line_error(res, "evaluate", "checkpoints/best/checkpoint.json", "experiment.data.order 'sideways'")


# -- class 8: inputs that are not regular files ---------------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "link_to_dev_zero", "broken_link"])
def test_a_mesh_part_that_is_not_a_regular_file_is_refused_not_dropped(tmp_path, cli, kind):
    obj = _mesh_object(tmp_path / "meshes", n_parts=2)
    bad = obj / "2_part.obj"
    if kind == "fifo":
        os.mkfifo(bad)
    elif kind == "link_to_dev_zero":
        bad.symlink_to("/dev/zero")
    else:
        bad.symlink_to(tmp_path / "nowhere.obj")
    out = tmp_path / "ds"
    res = cli("data", "meshes", tmp_path / "meshes", "--out", out, "--points", "16", "--workers", "1",
              "--no-progress")
    assert_one_line_error(res, "data", "2_part.obj", "a part file that is")
    assert_nothing_left(out)


# -- class 7: seeds name their flag; a part too large for its frame names the part ---------------

def _argparse_error(capsys, *args: object) -> tuple[int, str]:
    """Run ``spaformer ARGS`` expecting an argument error: (exit code, stripped stderr)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    return int(exc.value.code), capsys.readouterr().err.strip()


SEED_COMMANDS = {
    "assemble": ["assemble", "quickstart", "p.npy", "--out", "o"],
    "evaluate": ["evaluate", "quickstart", "ds"],
    "data_synth": ["data", "synth", "--out", "o"],
    "data_meshes": ["data", "meshes", "m", "--out", "o"],
    "demo": ["demo", "--out", "o"],
}


@pytest.mark.parametrize("command", sorted(SEED_COMMANDS))
@pytest.mark.parametrize("value", ["-1", str(2**32)])
def test_a_seed_out_of_range_names_the_flag(tmp_path, capsys, monkeypatch, command, value):
    monkeypatch.chdir(tmp_path)
    code, err = _argparse_error(capsys, *SEED_COMMANDS[command], "--seed", value)
    assert code == 2 and "\n" not in err, err
    assert f"error: argument --seed: a seed must be an integer from 0 to 4294967295, got {value}" in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_training_seed_out_of_range_names_the_key(tiny_dataset_dir, tmp_path, cli):
    run = tmp_path / "run"
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", f"train.out_dir={run}", "train.seed=-1")
    assert_one_line_error(res, "train", "train.seed must be an integer from 0 to 4294967295, got -1")
    assert_nothing_left(run)


def test_a_part_scaled_by_1e300_names_the_part(trained_run, tmp_path, cli):
    p0, p1 = _two_parts(tmp_path)
    np.save(p1, np.load(p1) * 1e300)  # finite, but the squares of its coordinates overflow float64
    res = cli("assemble", trained_run, p0, p1, "--out", tmp_path / "a", "--device", "cpu")
    assert_one_line_error(res, "assemble", "part 1 (p1.npy)", "too large to compute its frame")
    assert "Eigenvalues" not in res.err
    assert_nothing_left(tmp_path / "a")


# -- class 7: an input that exists but is not a regular file is never called "missing" -----------

KIND_WORDS = {"dir": "is a directory", "fifo": "is a FIFO (named pipe)", "device": "is a character device"}


def _make(kind: str, path: Path) -> Path:
    """A directory, a FIFO or a link to the character device /dev/null at ``path`` (replacing a file)."""
    if path.is_file():
        path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    {"dir": path.mkdir, "fifo": lambda: os.mkfifo(path), "device": lambda: path.symlink_to("/dev/null")}[kind]()
    return path


def _dataset_with(name: str):
    def case(tmp, kind, ds, run):
        data = Path(shutil.copytree(ds, tmp / "data"))
        _make(kind, data / name)
        return ["evaluate", run, data, "--no-progress", "--device", "cpu", "--out", tmp / "zrep"], name
    return case


def _h5_case(tmp, kind, ds, run):
    (tmp / "splits").mkdir()
    return ["data", "import-spaformer", _make(kind, tmp / "shapes_all.hdf5"), "--splits", tmp / "splits",
            "--out", tmp / "zout", "--no-progress"], "shapes_all.hdf5"


NOT_A_FILE_CASES = {  # name -> (the kinds it is checked for, case(tmp, kind, dataset, run) -> (args, fragment))
    "assemble_part": ("dir fifo device", lambda tmp, kind, ds, run: (
        ["assemble", run, _two_parts(tmp)[0], _make(kind, tmp / "parts" / "p1.npy"), "--out", tmp / "zout",
         "--device", "cpu"], "p1.npy")),
    "assemble_order_file": ("dir fifo device", lambda tmp, kind, ds, run: (
        ["assemble", run, *_two_parts(tmp), "--order-file", _make(kind, tmp / "order.txt"), "--out", tmp / "zout",
         "--device", "cpu"], "order.txt")),
    "train_config": ("dir fifo device", lambda tmp, kind, ds, run: (["train", _make(kind, tmp / "exp.yaml")],
                                                                   "exp.yaml")),
    "dataset_meta_json": ("dir fifo device", _dataset_with("meta.json")),
    "dataset_array": ("dir fifo device", _dataset_with("points.npy")),
    "dataset_split_file": ("dir fifo device", _dataset_with("splits/test.txt")),
    "spaformer_h5": ("dir fifo device", _h5_case),
    # A directory here is what these inputs should be; only the other kinds are wrong.
    "evaluate_checkpoint": ("fifo device", lambda tmp, kind, ds, run: (
        ["evaluate", _make(kind, tmp / "ckpt"), ds, "--device", "cpu", "--out", tmp / "zrep"], "ckpt")),
    "evaluate_dataset": ("fifo device", lambda tmp, kind, ds, run: (
        ["evaluate", run, _make(kind, tmp / "data"), "--device", "cpu", "--out", tmp / "zrep"], "data")),
    "mesh_root": ("fifo device", lambda tmp, kind, ds, run: (
        ["data", "meshes", _make(kind, tmp / "meshes"), "--out", tmp / "zout", "--no-progress"], "meshes")),
    "dgl_root": ("fifo device", lambda tmp, kind, ds, run: (
        ["data", "import-dgl", _make(kind, tmp / "dgl"), "--out", tmp / "zout", "--no-progress"], "dgl")),
}


@pytest.mark.parametrize(("case", "kind"), [(c, k) for c, (kinds, _) in sorted(NOT_A_FILE_CASES.items())
                                            for k in kinds.split()])
def test_an_input_that_is_not_a_regular_file_is_named_for_what_it_is(trained_run, tiny_dataset_dir, tmp_path,
                                                                      cli, case, kind):
    args, fragment = NOT_A_FILE_CASES[case][1](tmp_path, kind, tiny_dataset_dir, trained_run)
    res = cli(*args)
    assert_one_line_error(res, args[0], f"{fragment}: ", KIND_WORDS[kind])
    assert "missing" not in res.err and "does not exist" not in res.err, res.err
    for out in ("zout", "zrep"):
        assert_nothing_left(tmp_path / out)


# -- class 8: file and folder names that are not UTF-8 --------------------------------------------

BAD_NAME_CASES = {  # where the byte 0xff is -> (the second object's path parts, the folder the error names)
    "object_folder": ((b"chair", b"c\xff1", b"0_part.obj"), "chair/c\\xff1: the folder name 'c\\xff1' is not UTF-8"),
    "category_folder": ((b"ch\xffair", b"c1", b"0_part.obj"),
                        "ch\\xffair/c1: the folder name 'ch\\xffair' is not UTF-8"),
    "part_file": ((b"chair", b"c1", b"\xff_part.obj"),
                  "chair/c1: holds a mesh file whose name is not UTF-8 text ('\\xff_part.obj')"),
}


@pytest.mark.parametrize("case", sorted(BAD_NAME_CASES))
def test_a_non_utf8_name_drops_its_shape_naming_the_folder(tmp_path, capsys, case):
    parts, message = BAD_NAME_CASES[case]
    root = tmp_path / "meshes"
    good = _mesh_object(root, n_parts=2)  # meshes/chair/c0
    bad_dir = os.path.join(os.fsencode(root), *parts[:-1])
    os.makedirs(bad_dir)
    for name in (parts[-1], b"1_part.obj"):
        shutil.copy(good / "0_part.obj", os.fsdecode(os.path.join(bad_dir, name)))
    out = tmp_path / "ds"
    capsys.readouterr()
    code = main(["data", "meshes", str(root), "--out", str(out), "--points", "16", "--workers", "1", "--no-progress"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "built 1 of 2 shapes" in printed.out and "dropped 1: 1 SourceFormatError" in printed.out, printed.out
    assert message in printed.out, printed.out
    store = open_dataset(out)
    assert store.shape_ids == ["chair/c0"]
    report = json.loads((out / "import_report.json").read_text())
    assert [(d["kind"], message in d["reason"]) for d in report["dropped"]] == [("SourceFormatError", True)], report
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "meshes"]  # no ds.work/, no ds.tmp/


def test_a_non_utf8_name_of_the_only_object_is_one_line_and_leaves_nothing(tmp_path, cli):
    root = tmp_path / "meshes"
    good = _mesh_object(root, n_parts=1)
    os.rename(good, os.path.join(os.fsencode(root / "chair"), b"c\xff0"))
    out = tmp_path / "ds"
    res = cli("data", "meshes", root, "--out", out, "--points", "16", "--workers", "1", "--no-progress")
    assert_one_line_error(res, "data", "chair/c\\xff0: the folder name 'c\\xff0' is not UTF-8 text")
    assert_nothing_left(out)
