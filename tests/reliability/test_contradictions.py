"""Issue 16, classes 7-9: errors that name the input and the real problem; inputs that are not
regular files; datasets that contradict themselves."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from safetensors.torch import load_file, save_file

from .conftest import assert_nothing_left, assert_one_line_error
from .test_bad_inputs import _mesh_object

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
