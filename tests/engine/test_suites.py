import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from spaformer.cli import main
from spaformer.engine.suites import (
    RunSpec,
    Suite,
    TableSpec,
    builtin_suites,
    get_suite,
    run_config,
    run_suite,
    write_report,
)

TINY_SPAFORMER = [
    "model.pointnet_widths=[16,32]", "model.feature_dim=32", "model.d_model=32", "model.num_heads=4",
    "model.ffn_dim=64", "model.num_layers=2", "model.dropout=0.0", "model.max_parts=20",
]
COMMON = ["train.threads=1", "train.progress=false", "loss.matching_points=16", "train.batch_size=4",
          "train.val_every=1"]
TINY_GLOBAL = {"name": "global", "max_parts": 20, "pointnet_widths": [16, 32], "feature_dim": 32,
               "hidden_dim": 32}


def tiny_suite(epochs: int = 1) -> Suite:
    ep = f"train.epochs={epochs}"
    return Suite(
        "tiny", "three tiny models on box tables",
        tables=(TableSpec("cmp", "Tiny comparison"),
                TableSpec("enc", "Tiny encodings", metrics=("PA",))),
        runs=(
            RunSpec("spa", "quickstart", (*TINY_SPAFORMER, ep), table="cmp", row="SPAFormer",
                    cells=(("Table", "overall"),)),
            RunSpec("glob", "quickstart", (ep,), model=TINY_GLOBAL, table="cmp", row="global",
                    cells=(("Table", "Table"),)),
            RunSpec("vanilla", "quickstart", (*TINY_SPAFORMER, ep, "model.name=vanilla-transformer",
                                              "model.order_encoding=false", "model.relation_encoding=false",
                                              "model.symmetry_encoding=false"),
                    table="enc", row="none", flags=(("OEnc", False), ("SEnc", False))),
        ),
    )


def _test_summary(suite_dir: Path, run: str) -> dict:
    return json.loads((suite_dir / "runs" / run / "eval" / "test" / "metrics.json").read_text())["summary"]


def test_builtin_suites_have_the_paper_runs_and_valid_configs():
    suites = builtin_suites()
    assert {n: len(s.runs) for n, s in suites.items()} == {
        "paper-ablations": 14, "paper-ablations-quick": 14, "paper-comparison": 24,
        "paper-comparison-quick": 24, "multitask-vs-specific": 22, "multitask-vs-specific-quick": 22,
        "shapeassembly-comparison": 18, "shapeassembly-comparison-quick": 18}
    quick = suites["paper-ablations-quick"]
    enc = {r.name: run_config(r).model for r in quick.runs if r.table == "encodings"}
    assert len(enc) == 7
    assert (enc["encodings-5-or"]["order_encoding"], enc["encodings-5-or"]["relation_encoding"],
            enc["encodings-5-or"]["symmetry_encoding"]) == (True, True, False)
    order = run_config(quick.select(["order-random"])[0])
    assert (order.data.order, order.data.categories, order.train.epochs) == ("random", ["Chair"], 20)
    cmp = suites["paper-comparison"]
    dgl = run_config(cmp.select(["dgl-chair"])[0])
    assert dgl.model_name() == "dgl" and "d_model" not in dgl.model  # the baseline's own options only
    assert dgl.data.categories == ["Chair"] and dgl.train.epochs == 800
    vanilla = run_config(suites["paper-comparison-quick"].select(["vanilla-daily"])[0])
    assert vanilla.model_name() == "vanilla-transformer" and len(vanilla.data.categories) == 18
    multi = suites["multitask-vs-specific-quick"]
    assert sum(len(r.cells) for r in multi.runs if r.name == "multitask") == 22  # all + 21 categories


def test_shapeassembly_suites_cover_the_furniture_columns_on_their_own_data(tmp_path, capsys, monkeypatch):
    sa = get_suite("shapeassembly-comparison-quick")
    assert sa.data == "data/shapeassembly-quick"
    cols = {c for r in sa.runs for c, _ in r.cells}
    assert cols == {"Chair", "Table", "Storage"}
    rgl = run_config(sa.select(["rgl-net-storage"])[0])
    assert rgl.model_name() == "rgl-net" and rgl.data.categories == ["StorageFurniture"]
    assert rgl.train.epochs == 10
    # The set is never built automatically (its programs carry a non-commercial licence): a missing
    # one is a one-line error that says how to build it.
    monkeypatch.chdir(tmp_path)
    assert main(["benchmark", "shapeassembly-comparison-quick", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "data/shapeassembly-quick, which does not exist" in err and "spaformer data shapeassembly" in err
    assert not (tmp_path / "out").exists()


def test_list_and_unknown_suite(capsys):
    assert main(["benchmark", "--list"]) == 0
    out = capsys.readouterr().out
    assert "paper-comparison-quick" in out and "multitask-vs-specific" in out
    assert main(["benchmark", "paper-ablation"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'paper-ablation'" in err and "paper-ablations-quick" in err
    with pytest.raises(KeyError, match="no run 'nope'"):
        get_suite("paper-ablations").select(["nope"])


def test_report_only_writes_an_empty_report_without_training(tmp_path, capsys):
    assert main(["benchmark", "paper-comparison-quick", "--report-only", "--out", str(tmp_path)]) == 0
    assert not (tmp_path / "runs").exists()
    results = json.loads((tmp_path / "report/results.json").read_text())
    assert len(results["runs"]) == 24 and not any(r["finished"] for r in results["runs"].values())
    assert results["tables"]["comparison"]["columns"] == ["Chair", "Table", "Storage", "Daily"]
    readme = (tmp_path / "report/README.md").read_text()
    assert "0 of 24 runs finished" in readme and "| rgl-net | – |" in readme


def test_suite_runs_resumably_and_writes_the_report(tiny_dataset, tmp_path):
    suite, lines = tiny_suite(), []
    over = [f"data.path={tiny_dataset}", *COMMON]
    first = run_suite(suite, tmp_path, only=["spa"], overrides=over, log=lines.append)
    assert [o.status for o in first] == ["trained"]
    ckpt = tmp_path / "runs/spa/checkpoints/last/model.safetensors"
    mtime = ckpt.stat().st_mtime_ns
    outcomes = run_suite(suite, tmp_path, overrides=over, log=lines.append)
    assert [o.status for o in outcomes] == ["skipped", "trained", "trained"]
    assert ckpt.stat().st_mtime_ns == mtime  # the finished run was not retrained
    assert lines[0].startswith("[1/1] spa: trained 1 epoch in ") and ", test PA " in lines[0]
    assert lines[1].startswith("[1/3] spa: finished earlier (skipped), test PA")
    assert lines[2].startswith("[2/3] glob: trained 1 epoch in ")

    report = write_report(suite, tmp_path, command="spaformer benchmark tiny")
    results = json.loads((report / "results.json").read_text())
    spa = _test_summary(tmp_path, "spa")
    assert results["runs"]["spa"]["test"]["overall"] == spa["overall"]
    assert results["tables"]["cmp"]["rows"]["SPAFormer"]["Table"]["PA"] == spa["overall"]["PA"]
    glob_table = _test_summary(tmp_path, "glob")["per_category"]["Table"]
    assert results["tables"]["cmp"]["rows"]["global"]["Table"]["SCD"] == glob_table["SCD"]
    assert results["runs"]["glob"]["train"]["model"] == "global"
    readme = (report / "README.md").read_text()
    assert "| method | SCD | PA | CA | SR |" in readme
    assert "| method | OEnc | SEnc | PA |\n|---|:---:|:---:|---:|" in readme
    assert "| none |   |   | " in readme  # both flags off: no check marks
    assert "<=10 PA" in readme and "spaformer benchmark tiny" in readme and "Report written on: platform" in readme
    assert results["command"] == "spaformer benchmark tiny" and results["machine"]["cpus"] >= 1
    for png in ("cmp.png", "enc.png", "parts.png", "per_category.png"):
        assert (report / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


def test_unfinished_run_resumes_to_the_numbers_of_an_uninterrupted_one(tiny_dataset, tmp_path):
    over = [f"data.path={tiny_dataset}", *COMMON]
    one = Suite("s", "", (TableSpec("t", "t"),),
                (RunSpec("spa", "quickstart", tuple(TINY_SPAFORMER), table="t"),))
    run_suite(one, tmp_path / "a", overrides=[*over, "train.epochs=1"], log=lambda s: None)
    # as if the suite was killed after epoch 1 of 2: a last checkpoint, no test report yet
    (tmp_path / "a/runs/spa/eval/test/metrics.json").unlink()
    lines: list[str] = []
    outcome = run_suite(one, tmp_path / "a", overrides=[*over, "train.epochs=2"], log=lines.append)[0]
    assert (outcome.status, outcome.epochs) == ("resumed", 1)
    assert lines[0].startswith("[1/1] spa: resumed, trained 1 epoch in ")
    # killed after training, before the test report: only evaluated, to the same numbers
    before = _test_summary(tmp_path / "a", "spa")
    (tmp_path / "a/runs/spa/eval/test/metrics.json").unlink()
    outcome = run_suite(one, tmp_path / "a", overrides=[*over, "train.epochs=2"], log=lines.append)[0]
    assert (outcome.status, outcome.epochs) == ("evaluated", 0)
    assert lines[1].startswith("[1/1] spa: training had finished, evaluated in ")
    assert _test_summary(tmp_path / "a", "spa") == before
    run_suite(one, tmp_path / "b", overrides=[*over, "train.epochs=2"], log=lambda s: None)
    assert _test_summary(tmp_path / "a", "spa") == _test_summary(tmp_path / "b", "spa")


def test_killed_suite_resumes_without_retraining_finished_runs(tiny_dataset, tmp_path):
    out = tmp_path / "suite"
    cmd = [sys.executable, "-m", "spaformer", "benchmark", "paper-ablations-quick", *TINY_SPAFORMER, *COMMON,
           "train.epochs=3", "data.categories=null", "--out", str(out), "--data", str(tiny_dataset),
           "--only", "order-diagonal,order-random"]
    first_report = out / "runs/order-random/eval/test/metrics.json"
    second_last = out / "runs/order-diagonal/checkpoints/last/checkpoint.json"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while not (first_report.is_file() and second_last.is_file()) and proc.poll() is None:
        assert time.monotonic() < deadline, "the suite made no progress"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first_report.is_file()
    mtime = (out / "runs/order-random/checkpoints/last/model.safetensors").stat().st_mtime_ns
    before = json.loads(first_report.read_text())["summary"]

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    lines = [ln for ln in rerun.stdout.splitlines() if ln.startswith("[")]
    assert lines[0].startswith("[1/2] order-random: finished earlier (skipped)")
    assert lines[1].startswith("[2/2] order-diagonal: ")
    assert (out / "runs/order-random/checkpoints/last/model.safetensors").stat().st_mtime_ns == mtime
    assert _test_summary(out, "order-random") == before
    assert (out / "report/README.md").is_file() and (out / "report/results.json").is_file()
    assert main(["benchmark", "paper-ablations-quick", "--report-only", "--out", str(out)]) == 0
    results = json.loads((out / "report/results.json").read_text())
    assert results["command"].endswith("--only order-diagonal,order-random")  # the training command
    assert results["runs"]["order-random"]["finished"] and not results["runs"]["order-top_to_bottom"]["finished"]

    # the interrupted run ends with the numbers of an uninterrupted one
    ref = tmp_path / "ref"
    suite = get_suite("paper-ablations-quick")
    run_suite(suite, ref, only=["order-diagonal"], log=lambda s: None,
              overrides=[f"data.path={tiny_dataset}", *TINY_SPAFORMER, *COMMON, "train.epochs=3",
                         "data.categories=null"])
    assert _test_summary(out, "order-diagonal") == _test_summary(ref, "order-diagonal")


def test_a_failed_run_is_reported_and_the_suite_goes_on(tiny_dataset, tmp_path, monkeypatch):
    from spaformer.engine import trainer

    def fail(self):
        raise trainer.TrainingError(f"the training loss became nan in {self.run_dir.name}")

    monkeypatch.setattr(trainer.Trainer, "fit", fail)
    lines: list[str] = []
    outcomes = run_suite(tiny_suite(), tmp_path, only=["spa", "vanilla"],
                         overrides=[f"data.path={tiny_dataset}", *COMMON], log=lines.append)
    assert [o.status for o in outcomes] == ["failed", "failed"]
    assert lines[1].startswith("[2/2] vanilla: FAILED after ") and lines[1].endswith("nan in vanilla")
