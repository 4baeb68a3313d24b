"""evaluate_dataset over a tiny on-disk dataset, and the report it writes."""

from __future__ import annotations

import json

import pytest
import torch

from spaformer.data.record import BuildConfig, build_assembly
from spaformer.data.store import open_dataset, write_dataset
from spaformer.engine.evaluator import EvaluationReport, evaluate_dataset
from spaformer.scoring.metrics import MetricConfig
from spaformer.scoring.predictors import NoisyGT, gt_predictor, identity_predictor, parse_predictor


@pytest.fixture(scope="module")
def store(tmp_path_factory, hand):
    """Test split: a table (5 parts, 4 identical legs), a shelf of 11 identical boards stacked face
    to face (the only shape of more than 10 parts), two touching boxes. Train: moved and scaled
    copies of the table and of the boxes (the same records after normalisation; a shape is in one
    split only)."""
    cfg = BuildConfig(n_points=hand.GRID ** 3)
    legs = ["top", "leg", "leg", "leg", "leg"]
    table = hand.table_parts()
    shelf = [hand.grid_box((0, 0.1 * k, 0), (1.0, 0.1, 0.5)) for k in range(11)]
    shapes = [
        build_assembly(table, shape_id="table", category="Table", sem_labels=legs, config=cfg),
        build_assembly([p * 1.5 + 2.0 for p in table], shape_id="table_train", category="Table",
                       sem_labels=legs, config=cfg),
        build_assembly(shelf, shape_id="shelf", category="Shelf", config=cfg),
        build_assembly(hand.touching_boxes(), shape_id="boxes", category="Box", config=cfg),
        build_assembly([p * 1.5 + 2.0 for p in hand.touching_boxes()], shape_id="boxes_train", category="Box",
                       config=cfg),
    ]
    splits = {"train": ["table_train", "boxes_train"], "test": ["table", "shelf", "boxes"]}
    return open_dataset(write_dataset(tmp_path_factory.mktemp("eval") / "ds", shapes, splits))


def test_gt_scores_perfectly_overall_per_category_and_by_size(store):
    report = evaluate_dataset(gt_predictor, store, "test", batch_size=2, progress=False)
    overall = report.summary["overall"]
    assert (overall["shapes"], overall["parts"]) == (3, 5 + 11 + 2)
    assert overall["contacts"] > 0
    assert (overall["PA"], overall["CA"], overall["SR"], overall["SCD"]) == (100.0, 100.0, 100.0, 0.0)
    assert set(report.summary["per_category"]) == {"Table", "Shelf", "Box"}
    assert report.summary["by_parts"][">10"]["shapes"] == 1
    assert report.summary["by_parts"]["<=10"]["parts"] == 7
    assert [r.shape_id for r in report.records] == ["table", "shelf", "boxes"]


def test_noisy_gt_degrades_monotonically_with_sigma(store):
    sigmas = [0.003, 0.01, 0.03, 0.1, 0.3]
    rows = [evaluate_dataset(NoisyGT(s), store, "test", progress=False).summary["overall"] for s in sigmas]
    for key in ("SCD", "rot_err_deg", "trans_rmse"):
        values = [r[key] for r in rows]
        assert values == sorted(values) and len(set(values)) == len(values), (key, values)
    for key in ("PA", "CA", "SR"):
        values = [r[key] for r in rows]
        assert values == sorted(values, reverse=True), (key, values)
    assert rows[0]["PA"] == 100.0 and rows[-1]["PA"] < 50.0


def test_batching_and_threads_do_not_change_the_numbers(store):
    one = evaluate_dataset(NoisyGT(0.05), store, "test", batch_size=1, progress=False)
    all_ = evaluate_dataset(NoisyGT(0.05), store, "test", batch_size=3, progress=False)
    threaded = evaluate_dataset(NoisyGT(0.05), store, "test", batch_size=1, progress=False, jobs=2)
    assert one.summary["overall"] == pytest.approx(all_.summary["overall"])
    assert threaded.records == one.records
    for a, b in zip(one.records, all_.records, strict=True):
        assert a.shape_id == b.shape_id and a.matching == b.matching
        assert (a.n_correct, a.n_connected) == (b.n_correct, b.n_connected)
        assert a.scd == pytest.approx(b.scd, rel=1e-6)


def test_paper_compat_lowers_scd_of_a_mixed_batch(store):
    ours = evaluate_dataset(identity_predictor, store, "test", batch_size=3, progress=False)
    compat = evaluate_dataset(identity_predictor, store, "test", batch_size=3, paper_compat=True,
                              progress=False)
    assert compat.meta["protocol"] == "paper_compat" and ours.meta["protocol"] == "spaformer"
    assert compat.summary["overall"]["PA"] == ours.summary["overall"]["PA"]
    assert compat.summary["overall"]["SCD"] < ours.summary["overall"]["SCD"]
    # The 11-part shelf sets P_max: its own compat SCD is not divided by more than its parts, but
    # the origin is no candidate either, so it equals ours.
    shelf_ours = next(r for r in ours.records if r.shape_id == "shelf")
    shelf_compat = next(r for r in compat.records if r.shape_id == "shelf")
    assert shelf_compat.scd == pytest.approx(shelf_ours.scd, rel=1e-5)


def test_mean_pose_recovers_translations_of_a_seen_layout(store):
    predict = parse_predictor("mean-pose", store)
    report = evaluate_dataset(predict, store, "test", categories=["Table", "Box"], progress=False)
    # The train table and boxes are (after normalisation) the same records as the test ones: their mean translations are
    # the test GT translations; only the rotations (identity) differ.
    assert report.summary["overall"]["trans_rmse"] == pytest.approx(0.0, abs=1e-6)
    assert report.summary["overall"]["shapes"] == 2
    with pytest.raises(ValueError, match="'Shelf'"):
        evaluate_dataset(predict, store, "test", progress=False)


def test_report_files_are_written_atomically(store, tmp_path):
    report = evaluate_dataset(gt_predictor, store, "test", progress=False, predictor_name="gt")
    md, js = report.write(tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".spaformer-output.json", "metrics.json",
                                                                    "metrics.md"]
    data = json.loads(js.read_text())
    assert data["meta"]["predictor"] == "gt" and data["meta"]["split"] == "test"
    assert data["summary"]["overall"]["PA"] == 100.0
    assert [s["shape_id"] for s in data["shapes"]] == ["table", "shelf", "boxes"]
    assert data["shapes"][1]["n_parts"] == 11 and data["shapes"][1]["success"] is True
    text = md.read_text()
    assert text == report.to_markdown()
    assert "| overall | 3 | 18 | 0.000 | 100.00 | 100.00 | 100.00 |" in text
    assert "| >10 | 1 | 11 |" in text and "| Shelf |" in text
    best, worst = report.ranked(1)
    assert best[0].pa == 1.0 and worst[0].pa == 1.0


def test_report_markdown_marks_undefined_values():
    empty = {"shapes": 0, "parts": 0, "contacts": 0, "SCD": None, "PA": None, "CA": None, "SR": None,
             "PA_shape": None, "rot_err_deg": None, "trans_rmse": None}
    report = EvaluationReport({"overall": empty, "per_category": {}, "by_parts": {"<=10": empty}}, [])
    assert "| overall | 0 | 0 | – | – |" in report.to_markdown()


def test_bad_predictor_output_and_arguments(store):
    with pytest.raises(ValueError, match=r"shape \(2, 7\).*expected \("):
        evaluate_dataset(lambda b: torch.zeros(2, 7), store, "test", progress=False)
    with pytest.raises(TypeError, match="returned list"):
        evaluate_dataset(lambda b: [0.0], store, "test", progress=False)
    with pytest.raises(ValueError, match="batch_size"):
        evaluate_dataset(gt_predictor, store, "test", batch_size=0, progress=False)
    with pytest.raises(ValueError, match="no split 'nope'"):
        evaluate_dataset(gt_predictor, store, "nope", progress=False)
    with pytest.raises(ValueError, match="contradicts"):
        evaluate_dataset(gt_predictor, store, "test", paper_compat=True, config=MetricConfig(),
                         progress=False)
