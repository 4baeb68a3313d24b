"""Order modes: parsing, the ordered predictor (input, predicted, refine), attaching an order
predictor, assemble's independence of the input order, and evaluate --order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import spaformer
from spaformer.cli import main
from spaformer.data.loader import collate, to_sequence
from spaformer.data.orders import assembly_order
from spaformer.data.reorder import reorder_batch
from spaformer.engine.checkpoint import CheckpointError, model_meta, save_checkpoint
from spaformer.engine.ordering import (
    OrderedPredictor,
    OrderSpec,
    attach_order_predictor,
    load_order_predictor,
    order_predictor_dir,
    parse_order_spec,
)
from spaformer.models.registry import build_model, make_model_config
from spaformer.scoring.predictors import gt_predictor

N = 32


def _save(path: Path, name: str, fields: dict, order: str = "diagonal", inputs: dict | None = None) -> Path:
    torch.manual_seed(0)
    cfg = make_model_config(name, fields)
    data = {"points_per_part": N, **({"inputs": inputs} if inputs else {})}
    return save_checkpoint(path, build_model(name, cfg),
                           {"model": model_meta(name, cfg), "epoch": 0, "data": data,
                            "experiment": {"data": {"order": order}}})


def _pose_ckpt(path: Path, inputs: dict | None = None) -> Path:
    return _save(path, "spaformer", {"max_parts": 6, "pointnet_widths": [8, 16], "feature_dim": 16,
                                     "d_model": 16, "num_layers": 1, "num_heads": 2, "ffn_dim": 32},
                 inputs=inputs)


def _order_ckpt(path: Path, order: str = "diagonal") -> Path:
    return _save(path, "order_predictor", {"max_parts": 6, "pointnet_widths": [8, 16], "feature_dim": 16,
                                           "d_model": 16, "num_layers": 1, "num_heads": 2, "ffn_dim": 32}, order)


@pytest.fixture(scope="module")
def with_predictor(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ordering")
    pose = _pose_ckpt(root / "pose")
    attach_order_predictor(pose, _order_ckpt(root / "order"))
    return pose


def step_predictor(batch):
    """Poses whose x translation is each slot's step: reveals the order the model was shown."""
    out = torch.zeros(batch.num_parts, 7)
    out[:, 0] = batch.position.float()
    out[:, 3] = 1.0
    return out


def test_parse_order_spec():
    assert parse_order_spec("predicted") == OrderSpec("predicted")
    assert parse_order_spec("diagonal") == OrderSpec("pattern", pattern="diagonal")
    assert parse_order_spec(" 3, 1,0 ,2") == OrderSpec("explicit", text="3, 1,0 ,2")
    assert OrderSpec("input").label() == "input order"
    with pytest.raises(ValueError, match="--order: 'diagonl' is neither"):
        parse_order_spec("diagonl")


def test_input_and_refine_orders(tiny_shapes):
    table = tiny_shapes[0]
    diag = assembly_order(table, "diagonal")
    batch = collate([to_sequence(table, diag)])  # slots in GT diagonal order
    # input: the model sees the stored part order, so slot k (part diag[k]) is at step diag[k]
    shown = OrderedPredictor(step_predictor, OrderSpec("input"))(batch)
    assert shown[:, 0].tolist() == diag.astype(float).tolist()
    # refine with a perfect pose model: one re-assembly recovers the diagonal order, then it is stable
    refine = OrderedPredictor(gt_predictor, OrderSpec("refine"), "diagonal")
    poses = refine(batch)
    assert not np.array_equal(diag, np.arange(table.num_parts))  # the input order was not diagonal
    assert refine.last_orders[0].tolist() == list(range(table.num_parts)) and refine.refine_rounds == [1]
    torch.testing.assert_close(poses, batch.poses)
    with pytest.raises(ValueError, match="needs an order predictor"):
        OrderedPredictor(gt_predictor, OrderSpec("predicted"))
    with pytest.raises(ValueError, match="cannot be"):
        OrderedPredictor(gt_predictor, OrderSpec("refine"), "random")


def test_predicted_order_does_not_depend_on_the_batch_order(with_predictor, tiny_shapes):
    model = load_order_predictor(order_predictor_dir(with_predictor))
    a = tiny_shapes[0]
    batch = collate([to_sequence(a, np.arange(a.num_parts))])
    moved = reorder_batch(batch, [np.array([3, 0, 4, 1, 2])])
    ordered = OrderedPredictor(step_predictor, OrderSpec("predicted"), order_model=model)
    steps = ordered(batch)[:, 0].numpy()
    steps_moved = ordered(moved)[:, 0].numpy()
    by_part = np.empty_like(steps_moved)
    by_part[moved.orders.numpy()] = steps_moved
    assert steps.tolist() == by_part.tolist()  # part i is assembled at the same step either way


def test_attach_checks_what_it_attaches(tmp_path):
    pose = _pose_ckpt(tmp_path / "pose")
    assert order_predictor_dir(pose) is None
    with pytest.raises(CheckpointError, match="predicts 'top_to_bottom' orders"):
        attach_order_predictor(pose, _order_ckpt(tmp_path / "tb", "top_to_bottom"))
    with pytest.raises(CheckpointError, match="not an order predictor"):
        attach_order_predictor(pose, pose)
    out = attach_order_predictor(pose, _order_ckpt(tmp_path / "diag"))
    assert out == pose / "order_predictor" and order_predictor_dir(pose) == out
    assert json.loads((out / "checkpoint.json").read_text())["experiment"]["data"]["order"] == "diagonal"
    with pytest.raises(FileExistsError):
        attach_order_predictor(pose, tmp_path / "diag")


def skewed_parts(p: int = 5) -> list[np.ndarray]:
    rng = np.random.default_rng(4)
    return [rng.exponential(1.0, (N, 3)) * np.array([1.0, 0.5, 0.25]) * (1 + 0.3 * i) + np.array([1.5 * i, 0.2 * i, 0])
            for i in range(p)]


@pytest.fixture(scope="module")
def subset_model(tmp_path_factory) -> Path:
    """A pose checkpoint whose model reads 12 of each part's 32 points (data.inputs), with a predictor."""
    root = tmp_path_factory.mktemp("ordering_subset")
    pose = _pose_ckpt(root / "pose", inputs={"points": 12, "resample": False, "jitter": 0.0})
    attach_order_predictor(pose, _order_ckpt(root / "order"))
    return pose


@pytest.mark.parametrize("model", ["with_predictor", "subset_model"])
def test_assemble_gives_the_same_poses_whatever_the_file_order(model, tmp_path, request):
    with_predictor = request.getfixturevalue(model)
    parts = skewed_parts()
    files = []
    for i, pts in enumerate(parts):
        files.append(tmp_path / f"p{i}.npy")
        np.save(files[-1], pts)
    asm = spaformer.load(with_predictor)
    assert asm.default_order == "predicted" and asm.order_warning is None
    a = asm.assemble(files)
    assert a.record.num_points == N and asm.inputs.points == (12 if model == "subset_model" else None)
    perm = [3, 0, 4, 1, 2]
    b = asm.assemble([files[i] for i in perm])
    assert a.order_source == "predicted (default)"
    np.testing.assert_allclose(b.pred_poses, a.pred_poses[perm], atol=1e-5)
    np.testing.assert_allclose(b.transforms, a.transforms[perm], atol=1e-5)
    assert [b.names[i] for i in b.order] == [a.names[i] for i in a.order]
    # the input order, by contrast, follows the files
    c, d = asm.assemble(files, "input"), asm.assemble([files[i] for i in perm], "input")
    assert c.order.tolist() == d.order.tolist() == list(range(5))
    with pytest.raises(ValueError, match="--gt"):
        asm.assemble(files, "diagonal")


def test_evaluate_order_modes(tiny_dataset_dir, tmp_path, capsys):
    out = tmp_path / "refine"
    assert main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--split", "train", "--order", "refine",
                 "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "order refine vs diagonal: Kendall tau 1.000, exact match 100.0% (2 shapes)" in printed
    meta = json.loads((out / "metrics.json").read_text())["meta"]
    assert meta["order"] == "refine" and meta["order_scores"]["overall"]["exact_match"] == 100.0
    assert main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--order", "predicted",
                 "--no-progress"]) == 1
    assert "--order predicted: a trivial predictor" in capsys.readouterr().err
    orders = tmp_path / "orders.txt"
    orders.write_text("table_b 0,1,2,3,4\n")
    assert main(["evaluate", "--predictor", "gt", str(tiny_dataset_dir), "--order-file", str(orders),
                 "--no-progress"]) == 0
    assert "exact match" in capsys.readouterr().out


def test_likely_orders_by_hand():
    from spaformer.engine.ordering import likely_orders

    # scores 2, 1, 0: the mode is 0,1,2; next most likely swap the last two (log-odds 1) then the first two
    s = np.array([2.0, 1.0, 0.0])
    got = [o.tolist() for o in likely_orders(s, np.array([0, 1, 2]), 3)]
    assert got[0] == [0, 1, 2] and sorted(got[1:]) == [[0, 2, 1], [1, 0, 2]]
    # parts 1 and 2 identical: 0,2,1 is 0,1,2 again, so the second order is another group sequence
    got = [o.tolist() for o in likely_orders(s, np.array([0, 1, 1]), 2)]
    assert got == [[0, 1, 2], [1, 0, 2]]


def test_order_search_keeps_the_most_consistent_assembly(with_predictor, tiny_shapes):
    model = load_order_predictor(order_predictor_dir(with_predictor))
    a = tiny_shapes[0]
    batch = collate([to_sequence(a, np.arange(a.num_parts))])
    plain = OrderedPredictor(gt_predictor, OrderSpec("predicted"), order_model=model)
    search = OrderedPredictor(gt_predictor, OrderSpec("predicted"), order_model=model, search=3)
    # a perfect pose model gives the same assembly in every order: the first (predicted) order stays
    torch.testing.assert_close(search(batch), plain(batch))
    assert search.last_orders[0].tolist() == plain.last_orders[0].tolist() and search.label() == "predicted, best of 3"
    with pytest.raises(ValueError, match="--order-search"):
        OrderedPredictor(gt_predictor, OrderSpec("input"), search=2)


def test_demo_object_assembles_the_same_whatever_the_file_order():
    """The shipped quickstart weights (pose model + its order predictor) on a real demo object's meshes."""
    demo = Path(spaformer.__file__).parent / "assets" / "demo" / "table_benno_0141"
    files = sorted(demo.glob("part*.stl"))
    asm = spaformer.load("quickstart")
    assert asm.default_order == "predicted"
    a = asm.assemble(files, ground_truth=True)
    perm = [5, 2, 7, 0, 3, 6, 1, 4]
    b = asm.assemble([files[i] for i in perm], ground_truth=True)
    np.testing.assert_allclose(b.transforms, a.transforms[perm], atol=1e-5)
    np.testing.assert_allclose(b.part_errors, a.part_errors[perm], atol=1e-7)
    assert [b.names[i] for i in b.order] == [a.names[i] for i in a.order]


def test_checkpoint_evaluation_wraps_the_predictor_as_evaluate_does(with_predictor, tmp_path):
    from spaformer.data.inputs import InputConfig
    from spaformer.engine.inference import checkpoint_evaluation

    predicted = checkpoint_evaluation(with_predictor, "predicted")
    assert isinstance(predicted.predict, OrderedPredictor) and predicted.order == "diagonal"
    assert predicted.inputs == InputConfig() and predicted.info["checkpoint"] == str(with_predictor)
    gt = checkpoint_evaluation(with_predictor)  # no mode: the training pattern from the ground truth
    assert not isinstance(gt.predict, OrderedPredictor) and gt.order == "diagonal"
    assert checkpoint_evaluation(with_predictor, "top_to_bottom").order == "top_to_bottom"
    subset = checkpoint_evaluation(_pose_ckpt(tmp_path / "subset", inputs={"points": 16}), "input")
    assert subset.inputs.points == 16 and isinstance(subset.predict, OrderedPredictor)
    with pytest.raises(ValueError, match="order-search"):
        checkpoint_evaluation(with_predictor, "input", search=2)
