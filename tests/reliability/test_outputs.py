"""Issue 16, class 1: a command never deletes or writes into what it did not write.

The five data-deleting reproductions of the issue, the two dataset-changing ones (``evaluate --out
DS``, ``train --run-dir DS``), and the rule itself (:mod:`spaformer.safety`) on each writer.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from spaformer import safety
from spaformer.data.store import open_dataset, write_dataset

from .conftest import TINY_MODEL, assert_one_line_error
from .test_bad_inputs import _two_parts

TINY_TRAIN = [*TINY_MODEL, "train.progress=false", "train.threads=1", "train.epochs=1", "loss.matching_points=16"]


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` with its bytes (to show nothing changed)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _user_dir(d: Path) -> dict[str, bytes]:
    d.mkdir(parents=True, exist_ok=True)
    (d / "thesis.tex").write_text("months of work")
    (d / "results").mkdir(exist_ok=True)
    (d / "results" / "table.csv").write_text("1,2,3")
    return _tree(d)


@pytest.fixture
def dataset(tiny_dataset_dir, tmp_path) -> Path:
    """A private copy of the tiny dataset (the repro commands aim at it)."""
    return Path(shutil.copytree(tiny_dataset_dir, tmp_path / "DS"))


# -- the five reproductions of the issue ----------------------------------------------------------

def test_assemble_overwrite_into_the_installed_package_is_refused(trained_run, tmp_path, cli, monkeypatch):
    """``assemble ... --out <package>/assets --overwrite`` deleted the shipped weights and demo."""
    with pytest.raises(safety.UnsafeOutputError, match="lies inside the installed spaformer package"):
        safety.check_output_path(safety.package_dir() / "assets", "--out")  # the real package: nothing runs
    fake = tmp_path / "site-packages" / "spaformer"  # the command itself, aimed at a copy of the package
    (fake / "assets" / "weights" / "quickstart").mkdir(parents=True)
    (fake / "assets" / "weights" / "quickstart" / "model.safetensors").write_bytes(b"weights")
    before = _tree(fake)
    monkeypatch.setattr(safety, "package_dir", lambda: fake)
    res = cli("assemble", trained_run, *_two_parts(tmp_path), "--out", fake / "assets", "--overwrite")
    assert_one_line_error(res, "assemble", "--out", "lies inside the installed spaformer package")
    assert _tree(fake) == before


def test_train_overwrite_with_the_dataset_as_run_dir_is_refused(dataset, cli):
    before = _tree(dataset)
    res = cli("train", "quickstart", f"data.path={dataset}", "--run-dir", dataset, "--overwrite", *TINY_TRAIN)
    assert_one_line_error(res, "train", "--run-dir", "would delete the input", str(dataset))
    assert _tree(dataset) == before


def test_train_overwrite_of_a_run_dir_holding_the_dataset_is_refused(tiny_dataset_dir, tmp_path, cli):
    run = tmp_path / "run"
    assert cli("train", "quickstart", f"data.path={tiny_dataset_dir}", "--run-dir", run, *TINY_TRAIN).code == 0
    inner = Path(shutil.copytree(tiny_dataset_dir, run / "data"))
    before = _tree(run)
    res = cli("train", "quickstart", f"data.path={inner}", "--run-dir", run, "--overwrite", *TINY_TRAIN)
    assert_one_line_error(res, "train", "would delete the input", "(it is or holds it)")
    # the same with another dataset in the run dir than the one trained on: not a run dir any more
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", "--run-dir", run, "--overwrite", *TINY_TRAIN)
    assert_one_line_error(res, "train", "not a spaformer run directory", "it holds data")
    assert _tree(run) == before


def test_train_overwrite_of_the_current_directory_is_refused(tiny_dataset_dir, tmp_path, cli, monkeypatch):
    here = tmp_path / "project"
    before = _user_dir(here)
    monkeypatch.chdir(here)
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", "--run-dir", ".", "--overwrite", *TINY_TRAIN)
    assert_one_line_error(res, "train", "would delete the current directory")
    assert _tree(here) == before
    res = cli("train", "quickstart", f"data.path={tiny_dataset_dir}", "--run-dir", "..", "--overwrite", *TINY_TRAIN)
    assert_one_line_error(res, "train", "would delete the current directory")


def test_quickstart_into_a_user_folder_with_an_empty_checkpoints_dir_deletes_nothing(tiny_dataset_dir, tmp_path,
                                                                                   cli):
    d = tmp_path / "D"
    _user_dir(d)
    (d / "checkpoints").mkdir()
    before = _tree(d)
    res = cli("quickstart", "--data", tiny_dataset_dir, "--run-dir", d, "--no-progress", *TINY_TRAIN)
    assert_one_line_error(res, "quickstart", "not a spaformer run directory", "thesis.tex")
    assert _tree(d) == before and (d / "checkpoints").is_dir()


# -- writing into a dataset changes its content hash: refused -------------------------------------

def test_evaluate_into_the_dataset_is_refused(trained_run, dataset, cli):
    digest = open_dataset(dataset).content_hash()
    res = cli("evaluate", trained_run, dataset, "--out", dataset, "--no-progress", "--device", "cpu")
    assert_one_line_error(res, "evaluate", "--out", str(dataset))
    res = cli("evaluate", trained_run, dataset, "--out", dataset / "report", "--no-progress", "--device", "cpu")
    assert_one_line_error(res, "evaluate", "lies inside the input")
    assert open_dataset(dataset).content_hash() == digest


def test_train_into_the_dataset_without_overwrite_is_refused(dataset, cli):
    digest = open_dataset(dataset).content_hash()
    res = cli("train", "quickstart", f"data.path={dataset}", "--run-dir", dataset, *TINY_TRAIN)
    assert_one_line_error(res, "train", "--run-dir", str(dataset))
    res = cli("train", "quickstart", f"data.path={dataset}", "--run-dir", dataset / "run", *TINY_TRAIN)
    assert_one_line_error(res, "train", "lies inside the input")
    assert open_dataset(dataset).content_hash() == digest


# -- the ownership rule on each writer ------------------------------------------------------------

def test_train_overwrite_removes_only_a_run_directory_it_wrote(tiny_dataset_dir, tmp_path, cli):
    run = tmp_path / "run"
    train = ("train", "quickstart", f"data.path={tiny_dataset_dir}", "--run-dir", run, *TINY_TRAIN)
    assert cli(*train).code == 0
    assert (run / safety.MARKER).is_file()
    assert cli(*train, "--overwrite").code == 0  # ours, nothing else in it: replaced
    (run / "notes.txt").write_text("mine")
    res = cli(*train, "--overwrite")
    assert_one_line_error(res, "train", "not a spaformer run directory", "notes.txt")
    assert (run / "notes.txt").read_text() == "mine"


def test_assemble_overwrite_replaces_only_an_assembly_output(trained_run, tmp_path, cli):
    parts = _two_parts(tmp_path)
    out = tmp_path / "asm"
    assert cli("assemble", trained_run, *parts, "--out", out).code == 0
    assert cli("assemble", trained_run, *parts, "--out", out, "--overwrite").code == 0
    before = _user_dir(tmp_path / "mine")
    res = cli("assemble", trained_run, *parts, "--out", tmp_path / "mine", "--overwrite")
    assert_one_line_error(res, "assemble", "refusing to replace it", "thesis.tex")
    assert _tree(tmp_path / "mine") == before


def test_evaluate_replaces_a_report_as_a_whole_and_deletes_nothing_else(trained_run, tiny_dataset_dir, tmp_path, cli):
    out = tmp_path / "report"
    args = ("evaluate", trained_run, tiny_dataset_dir, "--out", out, "--no-progress", "--device", "cpu")
    assert cli(*args).code == 0
    assert cli(*args, "--overwrite").code == 0  # an earlier report is replaced as a whole
    assert sorted(p.name for p in out.iterdir()) == [safety.MARKER, "metrics.json", "metrics.md"]
    before = _user_dir(tmp_path / "mine")  # a folder of the user's: the report goes in, nothing else changes
    res = cli("evaluate", trained_run, tiny_dataset_dir, "--out", tmp_path / "mine", "--no-progress", "--overwrite")
    assert res.code == 0, res.err
    after = _tree(tmp_path / "mine")
    assert {k: after[k] for k in before} == before and set(after) - set(before) == {"metrics.json", "metrics.md"}


def test_dataset_overwrite_replaces_only_a_dataset(tiny_shapes, tmp_path):
    splits = {"train": ["table_a"], "test": ["table_b"]}
    out = write_dataset(tmp_path / "ds", tiny_shapes[:2], splits)
    write_dataset(out, tiny_shapes[:2], splits, overwrite=True)  # a dataset: replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(safety.UnsafeOutputError, match="notes.txt"):
        write_dataset(out, tiny_shapes[:2], splits, overwrite=True)
    before = _user_dir(tmp_path / "mine")
    with pytest.raises(safety.UnsafeOutputError, match="thesis.tex"):
        write_dataset(tmp_path / "mine", tiny_shapes[:2], splits, overwrite=True)
    assert _tree(tmp_path / "mine") == before
    assert (out / "notes.txt").is_file()


def test_data_build_over_the_current_directory_is_refused(tmp_path, cli, monkeypatch):
    here = tmp_path / "project"
    before = _user_dir(here)
    monkeypatch.chdir(here)
    res = cli("data", "synth", "--preset", "tiny", "--categories", "Chair", "--shapes", "4", "--workers", "1",
              "--out", ".", "--overwrite", "--quiet")
    assert_one_line_error(res, "data", "would delete the current directory")
    assert _tree(here) == before


def test_ownership_by_hand(tmp_path):
    kind = safety.REPORT_DIR
    d = tmp_path / "r"
    d.mkdir()
    assert not safety.owns(d, kind)  # empty, no marker
    (d / "metrics.json").write_text("{}")
    assert safety.owns(d, kind)  # written before markers existed: its names alone
    safety.write_marker(d, safety.ASSEMBLY_DIR, "x")
    assert not safety.owns(d, kind)  # the marker of another kind of output
    safety.write_marker(d, kind, "x")
    assert safety.owns(d, kind)
    (d / "renders").mkdir()
    assert safety.owns(d, kind)
    (d / "other.txt").write_text("")
    assert not safety.owns(d, kind)
    assert "other.txt" in safety.why_not_owned(d, kind)
    link = tmp_path / "link"
    link.symlink_to(d)
    assert not safety.owns(link, kind)
