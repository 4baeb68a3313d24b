"""``spaformer evaluate``: trivial predictors, checkpoints, the printed table, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spaformer.cli import main


def test_gt_predictor_prints_the_table_and_writes_the_report(tiny_dataset_dir, tmp_path, capsys):
    out = tmp_path / "report"
    rc = main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--no-progress", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "| overall | 1 | 5 | 0.000 | 100.00 | 100.00 | 100.00 |" in text
    assert "## By part count" in text and "## Per category" in text and "| Table |" in text
    data = json.loads((out / "metrics.json").read_text())
    assert data["meta"]["predictor"] == "gt" and data["meta"]["protocol"] == "spaformer"
    assert (out / "metrics.md").read_text().startswith("# Evaluation of `gt`")


def test_options_reach_the_evaluation(tiny_dataset_dir, tmp_path, capsys):
    out = tmp_path / "r"
    rc = main(["evaluate", "--predictor", "noisy-gt:0.05", str(tiny_dataset_dir), "--split", "train",
               "--order", "top_to_bottom", "--paper-compat", "--batch-size", "1", "--match-points", "0",
               "--no-progress", "--out", str(out)])
    assert rc == 0
    meta = json.loads((out / "metrics.json").read_text())["meta"]
    assert (meta["split"], meta["order"], meta["protocol"], meta["batch_size"]) == \
        ("train", "top_to_bottom", "paper_compat", 1)
    assert meta["metric_config"]["match_points"] is None
    assert "protocol `paper_compat`" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "message"), [
    (["--predictor", "gt", "CKPT", "DATA"], "with --predictor give only DATASET"),
    (["CKPT", "DATA", "DATA"], "give either --predictor SPEC DATASET or CHECKPOINT [DATASET]"),
    (["--predictor", "bogus", "DATA"], "unknown predictor 'bogus'"),
    (["--predictor", "noisy-gt:x", "DATA"], "needs a noise scale"),
    (["--predictor", "gt", "DATA", "--batch-size", "0"], "--batch-size must be >= 1"),
    (["--predictor", "gt", "DATA", "--split", "nope"], "no split 'nope'"),
    (["missing.ckpt", "DATA"], "missing.ckpt: no such checkpoint or run directory, nor the name of shipped"),
    (["--predictor", "identity", "DATA", "--render", "2"], "--render with --predictor needs --out DIR"),
    (["--predictor", "gt", "DATA", "--save-poses"], "--save-poses with --predictor needs --out DIR"),
    (["--predictor", "gt", "DATA", "--fit", "DATA"], "--fit is for --predictor mean-pose only"),
    (["--predictor", "gt", "DATA", "--min-parts", "4", "--max-parts", "3"], "--min-parts 4 is above --max-parts"),
    (["--predictor", "gt", "DATA", "--categories", "Sofa"], "no shapes of category Sofa"),
])
def test_user_errors_are_one_line(tiny_dataset_dir, capsys, args, message):
    argv = ["evaluate", *[str(tiny_dataset_dir) if a == "DATA" else a for a in args], "--no-progress"]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("spaformer evaluate: error:") and message in err and "\n" not in err


def test_missing_dataset_is_named(tmp_path, capsys):
    assert main(["evaluate", "--predictor", "gt", str(tmp_path / "nowhere")]) == 1
    assert "nowhere" in capsys.readouterr().err


def test_checkpoint_is_evaluated_on_its_own_data_with_the_report_next_to_it(tiny_dataset_dir, tmp_path,
                                                                            capsys):
    run = tmp_path / "run"
    assert main(["train", "quickstart", f"data.path={tiny_dataset_dir}", f"train.out_dir={run}", "train.epochs=1",
                 "train.progress=false", "train.threads=1", "model.pointnet_widths=[16,32]", "model.feature_dim=32",
                 "model.d_model=32", "model.num_heads=4", "model.ffn_dim=64", "model.num_layers=1"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--no-progress", "--render", "1"]) == 0
    text = capsys.readouterr().out
    assert "| overall |" in text
    data = json.loads((run / "eval" / "test" / "metrics.json").read_text())
    assert data["meta"]["dataset"] == str(tiny_dataset_dir)
    assert data["meta"]["checkpoint"]["model"] == "spaformer"
    assert list((run / "eval" / "test" / "renders").glob("*.png"))


def test_out_refuses_to_replace_a_report_without_overwrite(tiny_dataset_dir, tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    assert main(argv) == 1
    assert "already holds a report (metrics.md, metrics.json); pass --overwrite" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0 and (out / "metrics.json").is_file()


def test_save_poses_writes_every_shape_in_the_on_disk_part_order(tiny_dataset_dir, tmp_path):
    from spaformer.data.store import open_dataset

    out = tmp_path / "r"
    # the gt predictor returns the GT poses in assembly order; top_to_bottom permutes the parts, so the
    # file holds the stored poses only if the slots were put back in the on-disk order
    assert main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--split", "train", "--order",
                 "top_to_bottom", "--save-poses", "--no-progress", "--out", str(out)]) == 0
    doc = json.loads((out / "poses.json").read_text())
    store = open_dataset(tiny_dataset_dir)
    assert [s["shape_id"] for s in doc["shapes"]] == ["table_a", "pair_a"]
    for shape in doc["shapes"]:
        stored = store[store.index_of(shape["shape_id"])].poses
        assert np.allclose(shape["poses"], stored, atol=1e-6)
    assert doc["order"] == "top_to_bottom" and doc["split"] == "train"


def test_category_and_part_count_filters(tiny_dataset_dir, tmp_path):
    # all shapes (split None is not a CLI choice: use train, which holds table_a (5 parts), pair_a (2))
    def scored(*flags):
        out = tmp_path / "_".join(flags).replace("-", "")
        assert main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--split", "train", "--no-progress",
                     "--out", str(out), *flags]) == 0
        return [r["shape_id"] for r in json.loads((out / "metrics.json").read_text())["shapes"]]

    assert scored("--categories", "Box") == ["pair_a"]
    assert scored("--min-parts", "3") == ["table_a"]
    assert scored("--max-parts", "2") == ["pair_a"]
    assert scored("--min-parts", "2", "--max-parts", "5") == ["table_a", "pair_a"]


def test_mean_pose_needs_a_train_split_and_can_be_fitted_elsewhere(tiny_dataset_dir, tiny_shapes, tmp_path,
                                                                  capsys):
    from spaformer.data.store import write_dataset

    test_only = write_dataset(tmp_path / "test_only", tiny_shapes[:2], {"test": ["table_a", "table_b"]})
    assert main(["evaluate", "--predictor", "mean-pose", str(test_only), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "has no 'train' split to fit the mean poses on (has: test); give --fit DATASET[:SPLIT]" in err
    assert main(["evaluate", "--predictor", "mean-pose", str(test_only), "--fit", f"{tiny_dataset_dir}:train",
                 "--no-progress"]) == 0
    assert "| overall | 2 |" in capsys.readouterr().out
    assert main(["evaluate", "--predictor", "mean-pose", str(test_only), "--fit", f"{tiny_dataset_dir}:val",
                 "--no-progress"]) == 1  # val holds only a Box: no mean for the Table shapes
    assert "category 'Table'" in capsys.readouterr().err
