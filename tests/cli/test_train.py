"""``spaformer train``: a run with its progress bar on gives no warning, and off a terminal the bar is lines."""

from __future__ import annotations

import warnings

from spaformer.cli import main

TINY = ["model.pointnet_widths=[16,32]", "model.feature_dim=32", "model.d_model=32", "model.num_heads=4",
        "model.ffn_dim=64", "model.num_layers=1", "model.max_parts=8", "train.epochs=1", "train.batch_size=4",
        "train.threads=1", "loss.matching_points=16"]


def test_training_with_the_bar_warns_nothing_and_writes_lines_off_a_terminal(tiny_dataset_dir, tmp_path, capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["train", "quickstart", *TINY, f"data.path={tiny_dataset_dir}",
                     f"train.out_dir={tmp_path / 'run'}", "--device", "cpu"]) == 0
    # float() of the loss while it requires grad used to warn here, in the middle of the bar
    assert [str(w.message) for w in caught if "requires_grad" in str(w.message)] == []
    err = capsys.readouterr().err
    assert "\r" not in err and "epoch 1/1: 0/1 batch" in err  # stderr is not a terminal under capsys
