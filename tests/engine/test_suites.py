import json
import math
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from spaformer.cli import main
from spaformer.engine.config import ConfigError
from spaformer.engine.suite_report import curve_stats, format_cell
from spaformer.engine.suite_stats import cell_stats, rank
from spaformer.engine.suites import builtin_suites, get_suite, load_suite, run_suite, write_report

TINY_SPAFORMER = ["model.d_model=32", "model.num_heads=4", "model.ffn_dim=64", "model.num_layers=2",
                  "model.dropout=0.0", "model.max_parts=20"]
TINY_ENCODER = ["encoder.pointnet_widths=[16,32]", "encoder.feature_dim=32"]
COMMON = ["train.threads=1", "loss.matching_points=16"]

# A suite file as a user would write one: two tiny methods on the box tables, 2 seeds, 4 updates.
TINY_SUITE = f"""
description: two tiny models on box tables
config: quickstart
budget: {{updates: 4, batch_size: 4, val_every: 2, seeds: [0, 1]}}
encoder: {{pointnet_widths: [16, 32], feature_dim: 32}}
tables:
  - key: cmp
    title: Tiny comparison
    run_name: "{{row}}"
    columns:
      - {{label: Table, categories: [Table]}}
    rows:
      - label: SPAFormer
        slug: spa
        overrides: [{", ".join(TINY_SPAFORMER)}]
      - {{label: global, slug: glob, model: {{name: global, max_parts: 20, hidden_dim: 32}}}}
"""


def write_suite(tmp_path: Path, text: str = TINY_SUITE, name: str = "tiny") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def _test_summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "eval" / "test" / "metrics.json").read_text())["summary"]


def test_builtin_suites_are_fair_tables_of_the_paper_runs():
    suites = builtin_suites()
    assert {n: len(s.runs) for n, s in suites.items()} == {
        "paper-ablations": 14, "paper-ablations-quick": 14, "paper-comparison": 24,
        "paper-comparison-quick": 24, "multitask-vs-specific": 22, "multitask-vs-specific-quick": 22,
        "shapeassembly-comparison": 18, "shapeassembly-comparison-quick": 18}
    for name, s in suites.items():
        assert len(s.budget.seeds) == (3 if name.endswith("-quick") else 1), name
        for t in s.tables:  # every method of a table: the same updates, schedule and part encoder
            facts = set()
            for r in (r for r in s.runs if r.table == t.key):
                c = s.run_config(r)
                facts.add((c.train.epochs, c.train.batch_size, c.data.epoch_shapes, c.optim.decay_every,
                           tuple(c.model["pointnet_widths"]), c.model["feature_dim"]))
            assert len(facts) == 1, (name, t.key, facts)
    quick = suites["paper-comparison-quick"]
    # 500 updates at batch 8 in epochs of 50 updates (400 shapes), decay every 200 updates = 4 epochs
    lstm = quick.run_config(quick.select(["lstm-chair"])[0], seed=2)
    assert (lstm.train.epochs, lstm.train.batch_size, lstm.data.epoch_shapes, lstm.optim.decay_every,
            lstm.train.seed) == (10, 8, 400, 4, 2)
    assert lstm.model_name() == "lstm" and lstm.model["pointnet_widths"] == [32, 64, 128]
    abl = suites["paper-ablations-quick"]
    enc = {r.name: abl.run_config(r).model for r in abl.runs if r.table == "encodings"}
    assert len(enc) == 7
    assert (enc["encodings-5-or"]["order_encoding"], enc["encodings-5-or"]["relation_encoding"],
            enc["encodings-5-or"]["symmetry_encoding"]) == (True, True, False)
    order = abl.run_config(abl.select(["order-random"])[0])
    assert (order.data.order, order.data.categories) == ("random", ["Chair"])
    cmp = suites["paper-comparison"]
    dgl = cmp.run_config(cmp.select(["dgl-chair"])[0])
    assert dgl.model_name() == "dgl" and "d_model" not in dgl.model  # the baseline's own options only
    assert dgl.data.categories == ["Chair"] and dgl.train.epochs * 300 == 30000
    vanilla = quick.run_config(quick.select(["vanilla-daily"])[0])
    assert vanilla.model_name() == "vanilla-transformer" and len(vanilla.data.categories) == 18
    multi = suites["multitask-vs-specific-quick"]
    assert sum(len(r.cells) for r in multi.runs if r.name == "multitask") == 22  # all + 21 categories
    assert multi.run_config(multi.select(["multitask"])[0]).data.categories is None


def test_tie_rule_on_hand_made_numbers():
    a, b, c = cell_stats([10, 12, 14]), cell_stats([7, 8, 9]), cell_stats([9, 11, 13, None])
    assert (a.mean, a.std, a.n) == (12, 2, 3) and math.isclose(a.se, 2 / math.sqrt(3))
    assert (c.mean, c.n) == (11, 3)  # the unfinished seed is left out
    # PA: A best; C 1 below it, within 2 sqrt(4/3 + 4/3) = 3.27: a tie; B 4 below, beyond 2 sqrt(5/3) = 2.58
    assert rank({"A": a, "B": b, "C": c}, "PA") == {"A": "best", "C": "tie"}
    # SCD, lower is better: B best; C 3 above, beyond 2 sqrt(5/3) = 2.58; A 4 above
    assert rank({"A": a, "B": b, "C": c}, "SCD") == {"B": "best"}
    # the boundary: se 1 each, so ties up to 2 sqrt(2) = 2.83
    one = cell_stats([1, 3])
    assert rank({"x": one, "y": cell_stats([1 + 2.8, 3 + 2.8])}, "PA") == {"y": "best", "x": "tie"}
    assert rank({"x": one, "y": cell_stats([1 + 2.9, 3 + 2.9])}, "PA") == {"y": "best"}
    # one seed somewhere: nothing can be judged
    assert rank({"x": one, "y": cell_stats([5])}, "PA") == {}
    assert format_cell("PA", {**a.to_dict(), "mark": "best"}, 3) == "**12.0 ± 2.0**"
    assert format_cell("PA", {**cell_stats([9, 13]).to_dict(), "mark": "tie"}, 3) == "≈ **11.0 ± 2.8** (n=2)"
    assert format_cell("SCD", {**cell_stats([1.5]).to_dict(), "mark": None}, 1) == "1.50"
    assert format_cell("SCD", {**cell_stats([]).to_dict(), "mark": None}, 3) == "–"
    # learning curves: mean and std over seeds per update
    assert curve_stats([[[2, 10.0], [4, 20.0]], [[2, 14.0], [4, 20.0]]]) == [
        (2, 12.0, statistics.stdev([10, 14])), (4, 20.0, 0.0)]


def test_a_suite_file_defines_its_grid_flags_and_one_run_rows(tmp_path):
    path = write_suite(tmp_path, """
description: layout only
budget: {updates: 6, batch_size: 2, val_every: 3, lr_decay_every: 3}
encoder: {pointnet_widths: [8], feature_dim: 8}
overrides: [loss.matching_points=8]
tables:
  - key: enc
    title: encodings
    run_name: "enc-{row}"
    flags: {OEnc: model.order_encoding}
    columns: [{label: Table, categories: [Table], overrides: [data.order=random]}]
    rows: [{label: none, flags: {OEnc: false}}, {label: o, flags: {OEnc: true}}]
  - key: multi
    title: multi
    transpose: true
    columns: [{label: all}, {label: Table, categories: [Table]}, {label: Box, categories: [Box]}]
    rows: [{label: multitask, one_run: true}, {label: specific, skip: [all]}]
""")
    s = load_suite(path)
    assert s.name == "tiny" and [r.name for r in s.runs] == [
        "enc-none", "enc-o", "multitask", "specific-table", "specific-box"]
    none = s.run_config(s.runs[0])
    assert (none.model["order_encoding"], none.data.order, none.data.categories) == (False, "random", ["Table"])
    assert (none.train.epochs, none.train.batch_size, none.data.epoch_shapes, none.optim.decay_every) == (2, 2, 6, 1)
    assert none.loss.matching_points == 8 and none.model["pointnet_widths"] == [8]
    assert s.runs[2].cells == (("all", "overall"), ("Table", "Table"), ("Box", "Box"))
    assert s.runs[3].cells == (("Table", "overall"),)
    assert get_suite(str(path)).runs == s.runs  # a suite file runs by its path too
    assert s.with_overrides(["budget.updates=12", "encoder.feature_dim=4"]).budget.updates == 12


@pytest.mark.parametrize("edit, message", [
    ("overrides: [train.epochs=3]", "train.epochs is set by the suite's budget or encoder; change budget.updates"),
    ("budget: {updates: 5, batch_size: 2, val_every: 3}", "budget.updates (5) must be a multiple of budget.val_every"),
    ("tables: [{key: t, title: t, rows: [{label: x, model: {name: global, feature_dim: 8}}]}]",
     "model.feature_dim is set by the suite's encoder"),
    ("tables: [{key: t, title: t, rows: [{label: x, overides: []}]}]",
     "unknown key 'overides' (did you mean 'overrides'?)"),
])
def test_suite_file_errors_name_the_file_and_key(tmp_path, edit, message):
    base = ("description: d\nbudget: {updates: 6, batch_size: 2, val_every: 3}\n"
            "encoder: {pointnet_widths: [8], feature_dim: 8}\ntables: [{key: t, title: t, rows: [{label: x}]}]\n")
    key = edit.split(":")[0]
    text = "\n".join(ln for ln in base.splitlines() if not ln.startswith(key + ":")) + "\n" + edit + "\n"
    with pytest.raises(ConfigError) as e:
        load_suite(write_suite(tmp_path, text, "bad"))
    assert str(e.value).startswith(str(tmp_path / "bad.yaml")) and message in str(e.value)
    assert len(str(e.value).splitlines()) == 1


def test_list_and_unknown_suite(capsys):
    assert main(["benchmark", "--list"]) == 0
    out = capsys.readouterr().out
    assert "paper-comparison-quick" in out and "24 runs x 3 seeds" in out and "multitask-vs-specific" in out
    assert main(["benchmark", "paper-ablation"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'paper-ablation'" in err and "paper-ablations-quick" in err
    with pytest.raises(KeyError, match="no run 'nope'"):
        get_suite("paper-ablations").select(["nope"])


def test_shapeassembly_suites_cover_the_furniture_columns_on_their_own_data(tmp_path, capsys, monkeypatch):
    sa = get_suite("shapeassembly-comparison-quick")
    assert sa.data == "data/shapeassembly-quick"
    assert {c for r in sa.runs for c, _ in r.cells} == {"Chair", "Table", "Storage"}
    rgl = sa.run_config(sa.select(["rgl-net-storage"])[0])
    assert rgl.model_name() == "rgl-net" and rgl.data.categories == ["StorageFurniture"]
    # The set is never built automatically (its programs carry a non-commercial licence): a missing
    # one is a one-line error that says how to build it.
    monkeypatch.chdir(tmp_path)
    assert main(["benchmark", "shapeassembly-comparison-quick", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "data/shapeassembly-quick, which does not exist" in err and "spaformer data shapeassembly" in err
    assert not (tmp_path / "out").exists()


def test_report_only_writes_an_empty_report_without_training(tmp_path):
    assert main(["benchmark", "paper-comparison-quick", "--report-only", "--out", str(tmp_path)]) == 0
    assert not (tmp_path / "runs").exists()
    results = json.loads((tmp_path / "report/results.json").read_text())
    assert len(results["runs"]) == 24 and not any(r["finished"] for r in results["runs"].values())
    assert results["budget"]["updates"] == 500 and results["encoder"]["feature_dim"] == 128
    assert results["tables"]["comparison"]["columns"] == ["Chair", "Table", "Storage", "Daily"]
    readme = (tmp_path / "report/README.md").read_text()
    assert "0 of 72 runs x seeds finished" in readme and "| rgl-net | – |" in readme
    assert "500 optimizer updates at batch 8" in readme and "PointNet 32-64-128, feature 128" in readme


def test_yaml_suite_runs_seeds_resumably_and_reports_mean_std_ties_and_curves(tiny_dataset, tmp_path):
    suite, lines = load_suite(write_suite(tmp_path)), []
    out = tmp_path / "out"
    over = [f"data.path={tiny_dataset}", *COMMON]
    with pytest.raises(ConfigError, match="change budget.batch_size"):
        run_suite(suite, out, overrides=[*over, "train.batch_size=2"], log=lines.append)
    first = run_suite(suite, out, only=["spa"], overrides=over, log=lines.append)
    assert [(o.seed, o.status, o.updates) for o in first] == [(0, "trained", 4), (1, "trained", 4)]
    ckpt = out / "runs/spa/seed-0/checkpoints/last/model.safetensors"
    mtime = ckpt.stat().st_mtime_ns
    outcomes = run_suite(suite, out, overrides=over, log=lines.append)
    assert [o.status for o in outcomes] == ["skipped", "skipped", "trained", "trained"]
    assert ckpt.stat().st_mtime_ns == mtime  # the finished run was not retrained
    assert lines[0].startswith("[1/2] spa seed 0: trained 4 updates in ") and ", test PA " in lines[0]
    assert lines[2].startswith("[1/4] spa seed 0: finished earlier (skipped), test PA")
    assert lines[4].startswith("[3/4] glob seed 0: trained 4 updates in ")

    report = write_report(suite, out, command="spaformer benchmark tiny.yaml")
    results = json.loads((report / "results.json").read_text())
    readme = (report / "README.md").read_text()
    cells = results["tables"]["cmp"]["rows"]
    for run, row in (("spa", "SPAFormer"), ("glob", "global")):
        seeds = results["runs"][run]["seeds"]
        for s in ("0", "1"):  # every seed: 4 updates at batch 4, the suite's encoder, curve at 2 and 4
            train = seeds[s]["train"]
            assert (train["updates"], train["batch_size"], train["encoder"]) == (
                4, 4, {"pointnet_widths": [16, 32], "feature_dim": 32})
            assert [p[0] for p in train["curve"]] == [2, 4]
        pa = [_test_summary(out / "runs" / run / f"seed-{s}")["overall"]["PA"] for s in (0, 1)]
        cell = cells[row]["Table"]["PA"]
        assert cell["values"] == pa and cell["mean"] == statistics.fmean(pa)
        assert math.isclose(cell["std"], statistics.stdev(pa))
        assert f"{cell['mean']:.1f} ± {cell['std']:.1f}" in readme
        assert f"| {run} | quickstart | {'spaformer' if run == 'spa' else 'global'} | 2/2 (0, 1) | 4 | 4 | 16-32/32 |" \
            in readme
    for m in ("SCD", "PA", "CA", "SR"):  # the tie rule on the measured numbers
        a, b = cells["SPAFormer"]["Table"][m], cells["global"]["Table"][m]
        se = math.hypot(a["std"] / math.sqrt(2), b["std"] / math.sqrt(2))
        sign = -1 if m == "SCD" else 1
        best, other = (a, b) if sign * a["mean"] >= sign * b["mean"] else (b, a)
        assert best["mark"] == "best"
        assert other["mark"] == ("tie" if abs(best["mean"] - other["mean"]) <= 2 * se else None)
    assert "| method | SCD | PA | CA | SR |" in readme and "within two standard errors" in readme
    assert "4 optimizer updates at batch 4" in readme and "PointNet 16-32, feature 32" in readme
    assert "![learning curves: Tiny comparison](curves-cmp.png)" in readme
    for png in ("cmp.png", "curves-cmp.png", "parts.png", "per_category.png"):
        assert (report / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


def test_unfinished_run_resumes_to_the_numbers_of_an_uninterrupted_one(tiny_dataset, tmp_path):
    suite = load_suite(write_suite(tmp_path)).with_overrides(["budget.seeds=[0]"])
    over = [f"data.path={tiny_dataset}", *COMMON]
    short = suite.with_overrides(["budget.updates=2"])
    run_suite(short, tmp_path / "a", only=["spa"], overrides=over, log=lambda s: None)
    # as if the suite was killed after 2 of 4 updates: a last checkpoint, no test report yet
    (tmp_path / "a/runs/spa/seed-0/eval/test/metrics.json").unlink()
    lines: list[str] = []
    outcome = run_suite(suite, tmp_path / "a", only=["spa"], overrides=over, log=lines.append)[0]
    assert (outcome.status, outcome.updates) == ("resumed", 2)
    assert lines[0].startswith("[1/1] spa seed 0: resumed, trained 2 updates in ")
    # killed after training, before the test report: only evaluated, to the same numbers
    before = _test_summary(tmp_path / "a/runs/spa/seed-0")
    (tmp_path / "a/runs/spa/seed-0/eval/test/metrics.json").unlink()
    outcome = run_suite(suite, tmp_path / "a", only=["spa"], overrides=over, log=lines.append)[0]
    assert (outcome.status, outcome.updates) == ("evaluated", 0)
    assert lines[1].startswith("[1/1] spa seed 0: training had finished, evaluated in ")
    assert _test_summary(tmp_path / "a/runs/spa/seed-0") == before
    run_suite(suite, tmp_path / "b", only=["spa"], overrides=over, log=lambda s: None)
    assert _test_summary(tmp_path / "a/runs/spa/seed-0") == _test_summary(tmp_path / "b/runs/spa/seed-0")


def test_killed_suite_resumes_without_retraining_finished_runs(tiny_dataset, tmp_path):
    out = tmp_path / "suite"
    budget = ["budget.updates=6", "budget.batch_size=4", "budget.val_every=2", "budget.seeds=[0]",
              "budget.lr_decay_every=null"]
    cmd = [sys.executable, "-m", "spaformer", "benchmark", "paper-ablations-quick", *budget, *TINY_ENCODER,
           *TINY_SPAFORMER, *COMMON, "data.categories=null", "--out", str(out), "--data", str(tiny_dataset),
           "--only", "order-diagonal,order-random"]
    first_report = out / "runs/order-random/seed-0/eval/test/metrics.json"
    second_last = out / "runs/order-diagonal/seed-0/checkpoints/last/checkpoint.json"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while not (first_report.is_file() and second_last.is_file()) and proc.poll() is None:
        assert time.monotonic() < deadline, "the suite made no progress"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first_report.is_file()
    mtime = (out / "runs/order-random/seed-0/checkpoints/last/model.safetensors").stat().st_mtime_ns
    before = json.loads(first_report.read_text())["summary"]

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    lines = [ln for ln in rerun.stdout.splitlines() if ln.startswith("[")]
    assert lines[0].startswith("[1/2] order-random seed 0: finished earlier (skipped)")
    assert lines[1].startswith("[2/2] order-diagonal seed 0: ")
    assert (out / "runs/order-random/seed-0/checkpoints/last/model.safetensors").stat().st_mtime_ns == mtime
    assert _test_summary(out / "runs/order-random/seed-0") == before
    assert main(["benchmark", "paper-ablations-quick", *budget, "--report-only", "--out", str(out)]) == 0
    results = json.loads((out / "report/results.json").read_text())
    assert results["command"].endswith("--only order-diagonal,order-random")  # the training command
    assert results["runs"]["order-random"]["finished"] == 1
    assert results["runs"]["order-top_to_bottom"]["finished"] == 0

    # the interrupted run ends with the numbers of an uninterrupted one
    ref = tmp_path / "ref"
    suite = get_suite("paper-ablations-quick").with_overrides([*budget, *TINY_ENCODER])
    run_suite(suite, ref, only=["order-diagonal"], log=lambda s: None,
              overrides=[f"data.path={tiny_dataset}", *TINY_SPAFORMER, *COMMON, "data.categories=null"])
    assert _test_summary(out / "runs/order-diagonal/seed-0") == _test_summary(ref / "runs/order-diagonal/seed-0")


def test_a_failed_run_is_reported_and_the_suite_goes_on(tiny_dataset, tmp_path, monkeypatch):
    from spaformer.engine import trainer

    def fail(self):
        raise trainer.TrainingError(f"the training loss became nan in {self.run_dir.parent.name}")

    monkeypatch.setattr(trainer.Trainer, "fit", fail)
    lines: list[str] = []
    outcomes = run_suite(load_suite(write_suite(tmp_path)), tmp_path / "out",
                         overrides=[f"data.path={tiny_dataset}", *COMMON], log=lines.append)
    assert [o.status for o in outcomes] == ["failed"] * 4
    assert lines[3].startswith("[4/4] glob seed 1: FAILED after ") and lines[3].endswith("nan in glob")


def test_curve_of_a_run_scored_per_category_says_it_is_its_whole_validation_split(tmp_path, monkeypatch):
    """The multi-task model's cell is one category of its training set, but its curve is over every
    validation shape: its line in a category's panel must say so; a per-column run's line is its label."""
    from spaformer.engine import suite_report

    multi = get_suite("multitask-vs-specific-quick")
    table = multi.tables[0]
    curve = {"finished": True, "train": {"curve": [[50, 1.0], [100, 2.0]]}, "test": None}
    results = {"tables": {table.key: {"columns": ["Bag"]}},
               "runs": {r.name: {"seeds": {"0": curve}} for r in multi.runs}}
    legends = {}

    def keep(fig, path):
        legends.update({ax.get_title(): [t.get_text() for t in ax.get_legend().get_texts()]
                        for ax in fig.axes if ax.get_legend()})
        return path

    monkeypatch.setattr(suite_report, "_save", keep)
    suite_report._curves_chart(table, multi, results, tmp_path / "c.png")
    assert legends == {"Bag": ["multitask (its whole validation split)", "specific"]}


COMMITTED_REPORTS = Path(__file__).parents[2] / "docs" / "results"


@pytest.mark.parametrize("report", sorted(COMMITTED_REPORTS.glob("*-quick/results.json")), ids=lambda p: p.parent.name)
def test_committed_quick_reports_give_every_method_of_a_table_the_same_updates_encoder_and_seeds(report):
    """Issue 19's done-means on the reports in docs/results: every run of every table finished all of
    the suite's seeds with the same optimizer updates, batch size and part encoder."""
    doc = json.loads(report.read_text())
    assert len(doc["budget"]["seeds"]) == 3
    by_table: dict[str, set] = {}
    for name, run in doc["runs"].items():
        assert sorted(run["seeds"]) == sorted(map(str, doc["budget"]["seeds"])), name
        for seed in run["seeds"].values():
            train = seed["train"]
            assert seed["test"] is not None and train["curve"], name
            by_table.setdefault(run["table"], set()).add(
                (train["updates"], train["batch_size"], json.dumps(train["encoder"], sort_keys=True)))
    for table, facts in by_table.items():
        assert facts == {(doc["budget"]["updates"], doc["budget"]["batch_size"],
                          json.dumps(doc["encoder"], sort_keys=True))}, (table, facts)
