"""The report of a benchmark suite: tables of mean ± std over seeds with ties marked, learning curves.

:func:`write_report` writes ``suite_dir/report/``: ``results.json`` (every number: the budget and
encoder, per run and seed its training facts, validation curve and test summary, per table the
cells' statistics and marks), ``README.md`` (the paper-style tables, the <=10 / >10 parts table, the
runs with their updates, seeds and encoder) and PNG charts: per table a bar chart and the learning
curves (validation PA against optimizer updates, mean ± std over seeds, one line per row). Runs
not finished show as "–". The tie rule is :mod:`spaformer.engine.suite_stats`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import textwrap
from pathlib import Path
from typing import Any

from spaformer.engine.suite_spec import Suite, TableSpec, report_file_of, run_dir_of
from spaformer.engine.suite_stats import CellStats, cell_stats, rank

PARTS_KEYS = ("<=10", ">10")


def duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


# -- collecting --------------------------------------------------------------------------------------
def _train_info(run_dir: Path) -> dict[str, Any] | None:
    """Training facts of one seed from its last checkpoint: updates made, best update (by validation
    PA), training seconds, model, batch size, encoder and the validation curve ``[[update, PA], ...]``."""
    meta = run_dir / "checkpoints" / "last" / "checkpoint.json"
    if not meta.is_file():
        return None
    m = json.loads(meta.read_text())
    history = m.get("history", [])
    best_epoch = (m.get("best") or {}).get("epoch")
    exp = m.get("experiment", {})
    model = exp.get("model", {})
    widths = model.get("pointnet_widths")
    return {
        "updates": int(m["step"]),
        "epochs": int(m["epoch"]) + 1,
        "best_update": next((r["step"] for r in history if r.get("epoch") == best_epoch), None),
        "train_seconds": round(sum(float(r.get("epoch_seconds", 0.0)) for r in history), 1),
        "model": model.get("name"),
        "batch_size": exp.get("train", {}).get("batch_size"),
        "encoder": None if widths is None else {"pointnet_widths": widths, "feature_dim": model.get("feature_dim")},
        "curve": [[r["step"], r["val_PA"]] for r in history if r.get("val_PA") is not None],
    }


def _value(test: dict[str, Any] | None, key: str, metric: str) -> float | None:
    if test is None:
        return None
    s = test["overall"] if key == "overall" else test["per_category"].get(key)
    return None if s is None else s.get(metric)


def collect_results(suite: Suite, suite_dir: str | os.PathLike) -> dict[str, Any]:
    """Every number of the suite: the budget and encoder; per run its spec and per seed its training
    facts and test summary (``None`` for seeds not finished yet); per table the cells
    ``rows[row][column][metric]`` = ``{mean, std, n, values, mark}`` (mark: ``best``, ``tie`` or None)."""
    runs: dict[str, Any] = {}
    for spec in suite.runs:
        seeds = {}
        for seed in suite.budget.seeds:
            run_dir = run_dir_of(suite_dir, spec, seed)
            report = report_file_of(run_dir)
            summary = json.loads(report.read_text())["summary"] if report.is_file() else None
            seeds[str(seed)] = {
                "finished": summary is not None,
                "train": _train_info(run_dir),
                "test": None if summary is None else {k: summary[k] for k in ("overall", "per_category", "by_parts")},
            }
        runs[spec.name] = {
            "config": spec.config,
            "overrides": list(spec.overrides),
            "model": dict(spec.model) if spec.model is not None else None,
            "table": spec.table,
            "row": spec.label,
            "flags": dict(spec.flags),
            "finished": sum(s["finished"] for s in seeds.values()),
            "seeds": seeds,
        }
    tables: dict[str, Any] = {}
    for t in suite.tables:
        stats: dict[str, dict[str, dict[str, CellStats]]] = {}
        columns: list[str] = []
        for spec in suite.runs:
            if spec.table != t.key:
                continue
            row = stats.setdefault(spec.label, {})
            for column, key in spec.cells:
                if column not in columns:
                    columns.append(column)
                tests = [s["test"] for s in runs[spec.name]["seeds"].values()]
                row[column] = {m: cell_stats([_value(x, key, m) for x in tests]) for m in t.metrics}
        rows: dict[str, dict[str, dict[str, Any]]] = {r: {c: {} for c in cols} for r, cols in stats.items()}
        for c in columns:
            for m in t.metrics:
                marks = rank({r: cols[c][m] for r, cols in stats.items() if c in cols}, m)
                for r, cols in stats.items():
                    if c in cols:
                        rows[r][c][m] = {**cols[c][m].to_dict(), "mark": marks.get(r)}
        tables[t.key] = {"title": t.title, "columns": columns, "metrics": list(t.metrics), "rows": rows}
    return {"suite": suite.name, "description": suite.description, "source": suite.source,
            "budget": dataclasses.asdict(suite.budget), "encoder": dataclasses.asdict(suite.encoder),
            "runs": runs, "tables": tables}


# -- Markdown ----------------------------------------------------------------------------------------
def _num(metric: str, value: float) -> str:
    return f"{value:.2f}" if metric == "SCD" else f"{value:.1f}"


def format_cell(metric: str, cell: dict[str, Any] | None, seeds: int) -> str:
    """``mean ± std`` (``mean`` for one value; ``(n=K)`` when fewer than ``seeds`` seeds finished),
    bold when best, ``≈`` and bold when tied with the best; ``–`` without values."""
    if not cell or not cell.get("n"):
        return "–"
    text = _num(metric, cell["mean"])
    if cell.get("std") is not None:
        text += f" ± {_num(metric, cell['std'])}"
    if cell.get("mark"):
        text = f"**{text}**" if cell["mark"] == "best" else f"≈ **{text}**"
    if cell["n"] < seeds:
        text += f" (n={cell['n']})"
    return text


def md_table(header: list[str], body: list[list[str]], centred: int = 0) -> str:
    """A Markdown table: the first column left-aligned, the next ``centred`` centred, the rest right."""
    align = ["---"] + [":---:"] * centred + ["---:"] * (len(header) - 1 - centred)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def table_markdown(t: TableSpec, data: dict[str, Any], flags: dict[str, dict[str, bool]], seeds: int) -> str:
    """The table ``t`` laid out like the paper's: a row per method (check marks for its flags), per
    column its metrics; transposed (a row per column label) when ``t.transpose``."""
    rows, columns, metrics = data["rows"], data["columns"], t.metrics

    def cell(r: str, c: str, m: str) -> str:
        return format_cell(m, rows[r].get(c, {}).get(m), seeds)

    if t.transpose:
        header = [t.row_header] + [f"{r} {m}" for r in rows for m in metrics]
        return md_table(header, [[c] + [cell(r, c, m) for r in rows for m in metrics] for c in columns])
    flag_names = list(dict.fromkeys(k for r in rows for k in flags.get(r, {})))
    heads = [f"{c} {m}" if len(columns) > 1 else m for c in columns for m in metrics]
    body = []
    for r in rows:
        marks = ["✓" if flags.get(r, {}).get(f) else " " for f in flag_names]
        body.append([r] + marks + [cell(r, c, m) for c in columns for m in metrics])
    return md_table([t.row_header, *flag_names, *heads], body, centred=len(flag_names))


def _mean(values: list[float | None]) -> float | None:
    return cell_stats(values).mean


def _parts_markdown(results: dict[str, Any]) -> str:
    header = ["run"] + [f"{k} {m}" for k in PARTS_KEYS for m in ("SCD", "PA", "CA", "SR")]
    body = []
    for name, run in results["runs"].items():
        tests = [s["test"] for s in run["seeds"].values()]
        cells = []
        for k in PARTS_KEYS:
            for m in ("SCD", "PA", "CA", "SR"):
                v = _mean([((x or {}).get("by_parts", {}).get(k) or {}).get(m) for x in tests])
                cells.append("–" if v is None else _num(m, v))
        body.append([name, *cells])
    return md_table(header, body)


def _same(values: list[Any]) -> str:
    """One value when all seeds agree, else them all; ``–`` without any."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "–"
    shown = list(dict.fromkeys(json.dumps(v) for v in vals))
    return str(vals[0]) if len(shown) == 1 else ", ".join(str(v) for v in vals)


def _encoder_text(e: dict[str, Any] | None) -> str | None:
    return None if e is None else f"{'-'.join(map(str, e['pointnet_widths']))}/{e['feature_dim']}"


def runs_markdown(results: dict[str, Any]) -> str:
    """A row per run: config, model, seeds finished, updates, batch, encoder, best update, time."""
    body = []
    for name, r in results["runs"].items():
        trains = [s["train"] for s in r["seeds"].values()]
        got = [x for x in trains if x]
        body.append([
            name, r["config"], _same([x["model"] for x in got]),
            f"{r['finished']}/{len(r['seeds'])} ({', '.join(r['seeds'])})",
            _same([x["updates"] for x in got]), _same([x["batch_size"] for x in got]),
            _same([_encoder_text(x["encoder"]) for x in got]), _same([x["best_update"] for x in got]),
            duration(sum(x["train_seconds"] for x in got)) if got else "–",
        ])
    return md_table(["run", "config", "model", "seeds finished", "updates", "batch", "encoder", "best update",
                     "train time (all seeds)"], body)


# -- pictures ----------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    plt = _pyplot()
    tmp = path.with_name(path.stem + ".tmp.png")
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _bar_chart(t: TableSpec, data: dict[str, Any], path: Path) -> Path:
    """One panel per metric; groups of bars: the table's columns, one bar per row (mean, ± std)."""
    import numpy as np

    plt = _pyplot()
    rows, columns = list(data["rows"]), data["columns"]
    ncols = min(2, len(t.metrics))
    nrows = -(-len(t.metrics) // ncols)
    panel_w = max(4.5, 0.2 * len(columns) * len(rows) + 2.0)
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_w * ncols, 3.2 * nrows), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(t.metrics):]:
        ax.set_visible(False)
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(columns))
    for ax, m in zip(axes.flat, t.metrics, strict=False):
        for i, r in enumerate(rows):
            cells = [data["rows"][r].get(c, {}).get(m) or {} for c in columns]
            mean = [np.nan if c.get("mean") is None else c["mean"] for c in cells]
            std = [0.0 if c.get("std") is None else c["std"] for c in cells]
            ax.bar(x + (i - (len(rows) - 1) / 2) * width, mean, width, yerr=std, capsize=2, label=r)
        tilt = len(columns) > 4
        ax.set_xticks(x, columns, rotation=45 if tilt else 0, ha="right" if tilt else "center", fontsize=8)
        ax.set_ylim(bottom=0)
        ax.set_title(f"{m} ({'x1e3, lower is better' if m == 'SCD' else '%, higher is better'}); mean ± std",
                     fontsize=9)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(t.title, fontsize=10)
    return _save(fig, path)


def curve_stats(curves: list[list[list[float]]]) -> list[tuple[float, float, float]]:
    """``(update, mean PA, std PA)`` over the seeds' curves at every update any of them reached
    (std 0 where only one seed has a point)."""
    by_step: dict[float, list[float]] = {}
    for curve in curves:
        for step, pa in curve:
            by_step.setdefault(step, []).append(pa)
    out = []
    for step in sorted(by_step):
        s = cell_stats(by_step[step])
        out.append((step, s.mean, s.std or 0.0))
    return out


def _curves_chart(t: TableSpec, suite: Suite, results: dict[str, Any], path: Path) -> Path:
    """Validation PA against optimizer updates: a panel per table column, a line per row (the mean
    over seeds, shaded ± std). A run's validation PA is over its whole validation split, so a run
    whose cell is one category of a wider training set (the multi-task model) says so in its label."""
    plt = _pyplot()
    columns = results["tables"][t.key]["columns"]
    ncols = min(4, len(columns))
    nrows = -(-len(columns) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(5.5, 3.6 * ncols), 0.4 + 2.8 * nrows), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(columns):]:
        ax.set_visible(False)
    for ax, column in zip(axes.flat, columns, strict=False):
        for spec in suite.runs:
            cells = dict(spec.cells)
            if spec.table != t.key or column not in cells:
                continue
            label = spec.label if cells[column] == "overall" else f"{spec.label} (its whole validation split)"
            seeds = results["runs"][spec.name]["seeds"].values()
            pts = curve_stats([s["train"]["curve"] for s in seeds if s["train"]])
            if not pts:
                continue
            x, mean, std = zip(*pts, strict=True)
            (line,) = ax.plot(x, mean, marker="o", ms=2, lw=1.2, label=label)
            low = [m - s for m, s in zip(mean, std, strict=True)]
            high = [m + s for m, s in zip(mean, std, strict=True)]
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
        ax.set_title(column, fontsize=9)
        ax.set_xlabel("optimizer updates", fontsize=8)
        ax.set_ylabel("validation PA %", fontsize=8)
        ax.tick_params(labelsize=7)
        if ax.lines:
            ax.legend(fontsize=6, loc="best")
    seeds = ", ".join(map(str, suite.budget.seeds))
    title = f"{t.title}: validation PA (mean ± std over seeds {seeds})"
    fig.suptitle(textwrap.fill(title, width=int(18 * fig.get_figwidth())), fontsize=9)
    return _save(fig, path)


def _run_means(results: dict[str, Any], part: str) -> dict[str, dict[str, float]]:
    """Per run with a finished seed: ``{key: mean test PA over its seeds}`` of ``per_category`` or
    ``by_parts``."""
    out = {}
    for name, run in results["runs"].items():
        tests = [s["test"][part] for s in run["seeds"].values() if s["test"]]
        if tests:
            keys = list(dict.fromkeys(k for t in tests for k in t))
            out[name] = {k: _mean([(t.get(k) or {}).get("PA") for t in tests]) for k in keys}
    return out


def _per_category_chart(results: dict[str, Any], path: Path) -> Path | None:
    """A heat map of test PA (mean over seeds): a row per run, a column per category it was scored on."""
    import numpy as np

    plt = _pyplot()
    runs = _run_means(results, "per_category")
    if not runs:
        return None
    cats = sorted({c for pc in runs.values() for c in pc})
    grid = np.array([[np.nan if pc.get(c) is None else pc[c] for c in cats] for pc in runs.values()], dtype=float)
    fig, ax = plt.subplots(figsize=(4 + 0.45 * len(cats), 1.5 + 0.3 * len(runs)))
    im = ax.imshow(grid, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cats)), cats, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(runs)), list(runs), fontsize=7)
    for (i, j), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=6, color="w" if v < 60 else "k")
    fig.colorbar(im, ax=ax, label="test PA % (mean over seeds)")
    ax.set_title("test part accuracy per category", fontsize=10)
    return _save(fig, path)


def _parts_chart(results: dict[str, Any], path: Path) -> Path | None:
    """Test PA (mean over seeds) of every run on shapes with <= 10 and > 10 parts."""
    import numpy as np

    plt = _pyplot()
    runs = _run_means(results, "by_parts")
    if not runs:
        return None
    x = np.arange(len(runs))
    fig, ax = plt.subplots(figsize=(2 + 0.5 * len(runs), 3.8))
    for i, k in enumerate(PARTS_KEYS):
        vals = [bp.get(k) for bp in runs.values()]
        ax.bar(x + (i - 0.5) * 0.4, [np.nan if v is None else v for v in vals], 0.4, label=f"{k} parts")
    ax.set_xticks(x, list(runs), rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("test PA % (mean over seeds)")
    ax.legend(fontsize=8)
    ax.set_title("part accuracy by part count", fontsize=10)
    return _save(fig, path)


# -- the report --------------------------------------------------------------------------------------
def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def machine_info() -> dict[str, Any]:
    """Where the report was written: OS, CPU count, Python, torch and the GPU if any."""
    import platform

    import torch

    info: dict[str, Any] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
    }
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    return info


TIE_RULE = (
    "Each cell: mean ± sample standard deviation over the seeds (n=K: only K seeds finished). In each "
    "column and metric, **bold** is the best mean (highest; lowest for SCD) and `≈ **bold**` a mean "
    "within two standard errors of it (|m_a - m_b| <= 2 sqrt(se_a² + se_b²), se = std / sqrt(n)): a tie "
    "with the best. Nothing is marked where a cell has fewer than two seeds."
)


def write_report(suite: Suite, suite_dir: str | os.PathLike, command: str = "") -> Path:
    """Write ``suite_dir/report/`` (module docstring). Returns the report directory."""
    out = Path(suite_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    results = collect_results(suite, suite_dir)
    results["command"], results["machine"] = command, machine_info()
    flags = {spec.label: dict(spec.flags) for spec in suite.runs if spec.flags}
    n_seeds = len(suite.budget.seeds)
    lines = [f"# Benchmark `{suite.name}`", "", suite.summary + ".", ""]
    lines += [f"Every run, for every method of every table: {suite.budget.describe()}. Part encoder of every "
              f"model: {suite.encoder.describe()}. Suite file: `{suite.source}`.", ""]
    if suite.estimate:
        lines += [f"Expected cost (an estimate, not a measurement): {suite.estimate}.", ""]
    if command:
        lines += ["Produced by:", "", "```", command, "```", ""]
    lines += ["Report written on: " + ", ".join(f"{k} {v}" for k, v in results["machine"].items()) + ".", ""]
    done = sum(r["finished"] for r in results["runs"].values())
    lines += [f"{done} of {len(suite.runs) * n_seeds} runs x seeds finished. Metrics on the test split: SCD x1e3 "
              f"(lower is better), PA, CA, SR in % (higher is better); see docs/metrics.md.", "", TIE_RULE, ""]
    for t in suite.tables:
        data = results["tables"][t.key]
        lines += [f"## {t.title}", ""]
        if t.caption:
            lines += [t.caption, ""]
        lines += [table_markdown(t, data, flags, n_seeds), ""]
        bars = _bar_chart(t, data, out / f"{t.key}.png")
        curves = _curves_chart(t, suite, results, out / f"curves-{t.key}.png")
        lines += [f"![{t.title}]({bars.name})", "", "Learning curves: validation PA against optimizer updates "
                  "(mean ± std over seeds; each run's whole validation split).", "",
                  f"![learning curves: {t.title}]({curves.name})", ""]
    lines += ["## By part count (<= 10 / > 10 parts, mean over seeds)", "", _parts_markdown(results), ""]
    for pic in (_parts_chart(results, out / "parts.png"), _per_category_chart(results, out / "per_category.png")):
        if pic is not None:
            lines += [f"![{pic.stem}]({pic.name})", ""]
    lines += ["## Runs", "", "Updates, batch and encoder as each seed's last checkpoint records them.", "",
              runs_markdown(results), ""]
    _write_atomic(out / "results.json", (json.dumps(results, indent=1) + "\n").encode())
    _write_atomic(out / "README.md", "\n".join(lines).encode())
    return out
