import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from safetensors.torch import load_file

from spaformer.engine.trainer import RunExistsError, Trainer, TrainingError
from testkit.configs import TINY_SPAFORMER, tiny_config


def test_training_writes_checkpoints_logs_and_curves(tiny_dataset, tmp_path):
    result = Trainer(tiny_config(tiny_dataset, tmp_path / "run"), log=lambda s: None).fit()
    run = result.run_dir
    for f in ("config.yaml", "metrics.csv", "curves.png", "checkpoints/last/model.safetensors",
              "checkpoints/last/training.pt", "checkpoints/best/checkpoint.json"):
        assert (run / f).is_file(), f
    assert len(result.history) == 3
    assert {"train_total", "val_PA", "lr"} <= set(result.history[0])
    assert list((run / "tensorboard").iterdir())
    assert result.best_epoch == max(result.history, key=lambda r: r["val_PA"])["epoch"]


def test_snapshots_keep_the_weights_of_every_nth_epoch(tiny_dataset, tmp_path):
    result = Trainer(tiny_config(tiny_dataset, tmp_path / "run", "train.epochs=4", "train.snapshot_every=2"),
                     log=lambda s: None).fit()
    updates = result.history[0]["step"]  # per epoch
    snaps = sorted(p.name for p in (result.run_dir / "checkpoints").glob("step-*"))
    assert snaps == [f"step-{2 * updates:07d}", f"step-{4 * updates:07d}"]
    last = result.run_dir / "checkpoints" / snaps[-1]
    assert json.loads((last / "checkpoint.json").read_text())["step"] == 4 * updates
    assert not (last / "training.pt").exists()  # weights only: resuming reads checkpoints/last
    weights = load_file(last / "model.safetensors")
    assert weights.keys() == load_file(result.last_checkpoint / "model.safetensors").keys()


def test_the_log_says_how_the_step_runs_with_the_shapes_left(tiny_dataset, tmp_path):
    logs: list[str] = []
    cfg = tiny_config(tiny_dataset, tmp_path / "run", "train.epochs=2")
    Trainer(cfg, log=logs.append).fit()
    per_epoch = len((tiny_dataset / "splits" / "train.txt").read_text().split())
    line = next(s for s in logs if s.startswith("training step: "))
    assert f"torch.compile of the PointNet off (auto: {2 * per_epoch} training shapes, compiling pays" in line
    assert "the loss's KD-tree searches on 1 thread" in line
    logs.clear()
    Trainer(tiny_config(tiny_dataset, tmp_path / "run", "train.epochs=3"), resume=True, log=logs.append).fit()
    line = next(s for s in logs if s.startswith("training step: "))
    assert f"(auto: {per_epoch} training shapes," in line  # one epoch left


def test_existing_run_needs_resume_or_overwrite(tiny_dataset, tmp_path):
    cfg = tiny_config(tiny_dataset, tmp_path / "run", "train.epochs=1")
    Trainer(cfg, log=lambda s: None).fit()
    with pytest.raises(RunExistsError, match="--resume"):
        Trainer(cfg, log=lambda s: None).fit()
    Trainer(cfg, overwrite=True, log=lambda s: None).fit()


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tiny_dataset, tmp_path, monkeypatch):
    import spaformer.engine.trainer as trainer_mod

    real_loss, calls = trainer_mod.assembly_loss, []

    def loss_that_breaks_in_epoch_two(*args, **kwargs):
        calls.append(1)
        losses = real_loss(*args, **kwargs)
        if len(calls) > 3:  # 2 steps per epoch (8 train shapes, batch 4): step 4 is in epoch 2
            losses["total"] = losses["total"] * float("nan")
        return losses

    monkeypatch.setattr(trainer_mod, "assembly_loss", loss_that_breaks_in_epoch_two)
    cfg = tiny_config(tiny_dataset, tmp_path / "run", "train.epochs=3")
    with pytest.raises(TrainingError, match="last good checkpoint"):
        Trainer(cfg, log=lambda s: None).fit()
    last = tmp_path / "run/checkpoints/last/checkpoint.json"
    assert json.loads(last.read_text())["epoch"] == 0  # epoch 1 (0-based) is the one kept
    assert not (tmp_path / "run/checkpoints/last.tmp").exists()


def _train_cmd(data: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "spaformer", "train", "quickstart", *TINY_SPAFORMER, f"data.path={data}",
            f"train.out_dir={out}", "train.epochs=4", "train.batch_size=2", "train.progress=false",
            "train.threads=1", "train.val_every=2", "loss.matching_points=16", *extra]


def _weights(run: Path):
    return load_file(str(run / "checkpoints" / "last" / "model.safetensors"))


@pytest.mark.parametrize("seed", [1, 2])
def test_sigkill_mid_epoch_then_resume_gives_the_same_result(tiny_dataset, tmp_path, seed):
    reference = tmp_path / "reference"
    subprocess.run(_train_cmd(tiny_dataset, reference), check=True, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_train_cmd(tiny_dataset, killed), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    first = killed / "checkpoints" / "last" / "checkpoint.json"
    deadline = time.time() + 120
    while not first.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(random.Random(seed).uniform(0.0, 0.6))  # somewhere inside a later epoch
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    subprocess.run(_train_cmd(tiny_dataset, killed, "--resume"), check=True, capture_output=True)
    ref_w, got_w = _weights(reference), _weights(killed)
    assert ref_w.keys() == got_w.keys()
    for k in ref_w:
        assert (ref_w[k] == got_w[k]).all(), k
    assert _csv_without_timing(reference) == _csv_without_timing(killed)


def _csv_without_timing(run: Path) -> list[list[str]]:
    rows = [r.split(",") for r in (run / "metrics.csv").read_text().splitlines()]
    drop = rows[0].index("epoch_seconds")
    return [[c for i, c in enumerate(r) if i != drop] for r in rows]


def test_torchrun_two_cpu_processes_train_one_checkpoint(tiny_dataset, tmp_path):
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29517",
           "-m", "spaformer", "train", "quickstart", *TINY_SPAFORMER, f"data.path={tiny_dataset}",
           f"train.out_dir={out}", "train.epochs=2", "train.batch_size=4", "train.progress=false",
           "train.threads=1", "loss.matching_points=16"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (out / "checkpoints" / "last" / "model.safetensors").is_file()
    assert len((out / "metrics.csv").read_text().splitlines()) == 3  # header + 2 epochs, written once


def test_a_training_mix_with_augmentation_trains_and_validates_on_every_dataset(tiny_dataset, tmp_path):
    # The same tiny set twice under two names: a mix of two datasets, weights 3:1, 8 shapes an epoch.
    other = tmp_path / "other"
    other.symlink_to(tiny_dataset, target_is_directory=True)
    cfg = tiny_config(tiny_dataset, tmp_path / "run", f"data.mix=[{other}]", "data.mix_weights=[3,1]",
                      "data.epoch_shapes=8", "data.points_per_part=24", "data.resample=true",
                      "data.jitter=0.002", "data.merge_probability=0.5", "train.epochs=2")
    result = Trainer(cfg, log=lambda s: None).fit()
    row = result.history[-1]
    assert row["step"] == 2 * 2  # 8 shapes an epoch at batch 4
    assert {"val_PA", f"val_PA@{tiny_dataset.name}", "val_PA@other"} <= set(row)
    want = (3 * row[f"val_PA@{tiny_dataset.name}"] + row["val_PA@other"]) / 4
    assert abs(row["val_PA"] - want) < 1e-9
    meta = json.loads((result.last_checkpoint / "checkpoint.json").read_text())
    assert meta["data"]["inputs"] == {"points": 24, "resample": False, "jitter": 0.0}


def test_init_from_starts_from_a_checkpoints_weights_with_a_fresh_schedule(tiny_dataset, tmp_path):
    import torch

    from spaformer.engine.checkpoint import CheckpointError, load_checkpoint
    from spaformer.engine.weights import shipped_meta

    first = Trainer(tiny_config(tiny_dataset, tmp_path / "first", "train.epochs=2"), log=lambda s: None).fit()
    parent = load_checkpoint(first.last_checkpoint)
    start = str(first.last_checkpoint)
    # at a learning rate of 1e-9 the run ends where it started: at the parent's weights
    logs: list[str] = []
    cfg = tiny_config(tiny_dataset, tmp_path / "second", "train.epochs=1", "optim.lr=1e-9",
                      f"train.init_from={start}")
    second = Trainer(cfg, log=logs.append).fit()
    child = load_checkpoint(second.last_checkpoint)
    assert child.state_dict.keys() == parent.state_dict.keys()
    learned = [k for k in parent.state_dict if "running_" not in k and "num_batches" not in k]  # not BN stats
    assert all(torch.allclose(child.state_dict[k], parent.state_dict[k], atol=1e-6) for k in learned)
    fresh = Trainer(tiny_config(tiny_dataset, tmp_path / "fresh", "train.epochs=1", "optim.lr=1e-9"),
                    log=lambda s: None).fit()
    scratch = load_checkpoint(fresh.last_checkpoint).state_dict
    assert not any(torch.allclose(scratch[k], parent.state_dict[k], atol=1e-6) for k in learned if "weight" in k)
    steps = first.history[0]["step"]
    assert second.history[0]["step"] == steps  # the update count starts fresh
    assert second.history[0]["lr"] == pytest.approx(1e-9)
    assert child.meta["init_from"] == {"checkpoint": start, "step": 2 * steps,
                                       "data": parent.meta["data"]["hash"]}
    assert shipped_meta(child.meta)["init_from"]["step"] == 2 * steps
    # weights shipped from the parent keep its data hash, so a run started from them records it too
    assert shipped_meta(parent.meta)["data"]["hash"] == parent.meta["data"]["hash"]
    assert any("starting from the weights of" in s and f"after {2 * steps} updates" in s for s in logs)
    # resuming reads the run's own checkpoint and keeps where its weights came from
    resumed = Trainer(tiny_config(tiny_dataset, tmp_path / "second", "train.epochs=2", "optim.lr=1e-9",
                                  f"train.init_from={start}"), resume=True, log=lambda s: None).fit()
    assert load_checkpoint(resumed.last_checkpoint).meta["init_from"]["step"] == 2 * steps
    # a run from those weights keeps where they came from in turn: the whole chain
    third = Trainer(tiny_config(tiny_dataset, tmp_path / "grandchild", "train.epochs=1",
                                f"train.init_from={resumed.last_checkpoint}"), log=lambda s: None).fit()
    chain = load_checkpoint(third.last_checkpoint).meta["init_from"]
    assert chain["checkpoint"] == str(resumed.last_checkpoint) and chain["step"] == 2 * steps
    assert chain["init_from"] == child.meta["init_from"]
    # another model config is refused, naming the entry, before a run directory is made
    wider = tiny_config(tiny_dataset, tmp_path / "third", "model.ffn_dim=128", f"train.init_from={start}")
    with pytest.raises(CheckpointError, match="ffn_dim: 64 there, 128 here"):
        Trainer(wider, log=lambda s: None).fit()
    assert not (tmp_path / "third").exists()


def test_grow_layers_starts_a_deeper_model_from_a_shallower_checkpoint(tiny_dataset, tmp_path):
    import torch

    from spaformer.engine.checkpoint import CheckpointError, load_checkpoint
    from spaformer.engine.config import ConfigError

    first = Trainer(tiny_config(tiny_dataset, tmp_path / "first", "train.epochs=1", "model.num_layers=1"),
                    log=lambda s: None).fit()
    start = str(first.last_checkpoint)
    parent = load_checkpoint(first.last_checkpoint).state_dict
    deeper = tiny_config(tiny_dataset, tmp_path / "deeper", "train.epochs=1", "optim.lr=1e-9",
                         "model.num_layers=3", f"train.init_from={start}")
    with pytest.raises(CheckpointError, match=r"num_layers: 1 there, 3 here\) \(train.grow_layers=true adds"):
        Trainer(deeper, log=lambda s: None).fit()
    assert not (tmp_path / "deeper").exists()
    logs: list[str] = []
    grown = Trainer(tiny_config(tiny_dataset, tmp_path / "grown", "train.epochs=1", "optim.lr=1e-9",
                                "model.num_layers=3", f"train.init_from={start}", "train.grow_layers=true"),
                    log=logs.append).fit()
    child = load_checkpoint(grown.last_checkpoint)
    assert child.model_config["num_layers"] == 3
    assert child.meta["init_from"]["num_layers"] == 1
    assert any("encoder: 1 trained layers + 2 identity layers" in s for s in logs)
    learned = [k for k in parent if "running_" not in k and "num_batches" not in k]  # not BN stats
    assert all(torch.allclose(child.state_dict[k], parent[k], atol=1e-6) for k in learned)
    assert child.state_dict["encoder.layers.2.attn.out.weight"].abs().max() < 1e-6  # still (almost) zero
    # never more layers than the run's model, and only with init_from
    fewer = tiny_config(tiny_dataset, tmp_path / "fewer", "model.num_layers=1",
                        f"train.init_from={grown.last_checkpoint}", "train.grow_layers=true")
    with pytest.raises(CheckpointError, match=r"num_layers: 3 there, 1 here\) \(train.grow_layers lets"):
        Trainer(fewer, log=lambda s: None).fit()
    # post-norm layers cannot start as identities: refused before a run directory is made
    post = Trainer(tiny_config(tiny_dataset, tmp_path / "post", "train.epochs=1", "model.num_layers=1",
                               "model.norm_first=false"), log=lambda s: None).fit()
    deeper_post = tiny_config(tiny_dataset, tmp_path / "post3", "model.num_layers=3", "model.norm_first=false",
                              f"train.init_from={post.last_checkpoint}", "train.grow_layers=true")
    with pytest.raises(CheckpointError, match="grow_layers needs a pre-norm model"):
        Trainer(deeper_post, log=lambda s: None).fit()
    assert not (tmp_path / "post3").exists()
    with pytest.raises(ConfigError, match="train.grow_layers needs train.init_from"):
        tiny_config(tiny_dataset, tmp_path / "none", "train.grow_layers=true").validate()


def test_grow_feedback_adds_pose_feedback_passes_to_trained_weights(tiny_dataset, tmp_path):
    import torch

    from spaformer.engine.checkpoint import CheckpointError, load_checkpoint, load_training_state
    from spaformer.engine.config import ConfigError

    first = Trainer(tiny_config(tiny_dataset, tmp_path / "first", "train.epochs=1"), log=lambda s: None).fit()
    start = str(first.last_checkpoint)
    parent = load_checkpoint(first.last_checkpoint).state_dict
    with pytest.raises(CheckpointError, match=r"feedback_passes: 0 there, 1 here\) \(train.grow_feedback=true adds"):
        Trainer(tiny_config(tiny_dataset, tmp_path / "plain", "model.feedback_passes=1", f"train.init_from={start}"),
                log=lambda s: None).fit()
    assert not (tmp_path / "plain").exists()
    logs: list[str] = []
    grown = Trainer(tiny_config(tiny_dataset, tmp_path / "grown", "train.epochs=1", "optim.lr=1e-9",
                                "model.feedback_passes=1", f"train.init_from={start}", "train.grow_feedback=true",
                                "optim.grown_lr_factor=10"),
                    log=logs.append).fit()
    child = load_checkpoint(grown.last_checkpoint)
    assert child.model_config["feedback_passes"] == 1
    assert child.meta["init_from"]["feedback_passes"] == 0
    assert any("0 trained feedback passes + 1 that change nothing yet" in s for s in logs)
    learned = [k for k in parent if "running_" not in k and "num_batches" not in k]  # not BN stats
    assert all(torch.allclose(child.state_dict[k], parent[k], atol=1e-6) for k in learned)
    assert torch.allclose(child.state_dict["feedback.0.head.rotation.bias"], parent["head.rotation.bias"], atol=1e-6)
    # the grown pass's embedding learns at 10 x optim.lr (its copied encoder and head at optim.lr),
    # in a second parameter group that survives --resume
    groups = load_training_state(grown.last_checkpoint)["optimizer"]["param_groups"]
    assert len(groups) == 2 and groups[1]["lr"] == pytest.approx(10 * groups[0]["lr"])
    feedback = [k for k in child.state_dict if k.startswith("feedback.0.embed.")]
    assert len(groups[1]["params"]) == len(feedback)
    Trainer(tiny_config(tiny_dataset, tmp_path / "grown", "train.epochs=2", "optim.lr=1e-9",
                        "model.feedback_passes=1", f"train.init_from={start}", "train.grow_feedback=true",
                        "optim.grown_lr_factor=10"), resume=True, log=lambda s: None).fit()
    resumed = load_training_state(grown.last_checkpoint)["optimizer"]["param_groups"]
    assert [len(g["params"]) for g in resumed] == [len(g["params"]) for g in groups]
    # a checkpoint saved before feedback_passes existed reads as 0 passes (the config's default)
    meta_path = first.last_checkpoint / "checkpoint.json"
    old = tmp_path / "old"
    import shutil
    shutil.copytree(first.last_checkpoint, old)
    meta = json.loads(meta_path.read_text())
    del meta["model"]["config"]["feedback_passes"], meta["model"]["config"]["feedback_shrink"]
    (old / "checkpoint.json").write_text(json.dumps(meta))
    again = Trainer(tiny_config(tiny_dataset, tmp_path / "again", "train.epochs=1", f"train.init_from={old}"),
                    log=lambda s: None).fit()
    assert load_checkpoint(again.last_checkpoint).meta["init_from"]["checkpoint"] == str(old)
    # feedback_shrink changes no weight: trained weights train on with another value
    shrunk = Trainer(tiny_config(tiny_dataset, tmp_path / "shrunk", "train.epochs=1", "model.feedback_passes=1",
                                 "model.feedback_shrink=0.3", f"train.init_from={grown.last_checkpoint}"),
                     log=lambda s: None).fit()
    assert load_checkpoint(shrunk.last_checkpoint).model_config["feedback_shrink"] == 0.3
    with pytest.raises(CheckpointError, match=r"feedback_passes: 1 there, 0 here\) \(train.grow_feedback lets"):
        Trainer(tiny_config(tiny_dataset, tmp_path / "fewer", f"train.init_from={grown.last_checkpoint}",
                            "train.grow_feedback=true"), log=lambda s: None).fit()
    with pytest.raises(ConfigError, match="train.grow_feedback needs train.init_from"):
        tiny_config(tiny_dataset, tmp_path / "none", "train.grow_feedback=true").validate()


def test_grow_hypotheses_trains_pose_hypotheses_from_trained_weights(tiny_dataset, tmp_path):
    import torch

    from spaformer.engine.checkpoint import CheckpointError, load_checkpoint, load_training_state
    from spaformer.engine.config import ConfigError

    first = Trainer(tiny_config(tiny_dataset, tmp_path / "first", "train.epochs=1"), log=lambda s: None).fit()
    start = str(first.last_checkpoint)
    with pytest.raises(CheckpointError, match=r"hypotheses: 1 there, 3 here\) \(train.grow_hypotheses=true adds"):
        Trainer(tiny_config(tiny_dataset, tmp_path / "plain", "model.hypotheses=3", f"train.init_from={start}"),
                log=lambda s: None).fit()
    logs: list[str] = []
    grown = Trainer(tiny_config(tiny_dataset, tmp_path / "grown", "train.epochs=1", "model.hypotheses=3",
                                f"train.init_from={start}", "train.grow_hypotheses=true", "optim.grown_lr_factor=10"),
                    log=logs.append).fit()
    child = load_checkpoint(grown.last_checkpoint)
    assert child.model_config["hypotheses"] == 3 and child.meta["init_from"]["hypotheses"] == 1
    assert any("1 trained pose heads + 2 perturbed copies" in s for s in logs)
    header, row = (r.split(",") for r in (tmp_path / "grown" / "metrics.csv").read_text().splitlines()[:2])
    assert float(row[header.index("train_confidence")]) > 0  # the winner-takes-all loss, with its cross-entropy
    # the new heads and the confidence head learn at 10 x optim.lr, in a second group
    groups = load_training_state(grown.last_checkpoint)["optimizer"]["param_groups"]
    assert len(groups) == 2 and groups[1]["lr"] == pytest.approx(10 * groups[0]["lr"])
    assert len(groups[1]["params"]) == len([k for k in child.state_dict if k.startswith("hypotheses.")])
    assert torch.is_tensor(child.state_dict["hypotheses.confidence.2.weight"])
    with pytest.raises(ConfigError, match="train.grow_hypotheses needs train.init_from"):
        tiny_config(tiny_dataset, tmp_path / "none", "train.grow_hypotheses=true").validate()
