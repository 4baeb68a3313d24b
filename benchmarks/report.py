"""Print the Markdown tables of ``docs/performance.md`` from the benchmark JSON files.

    python benchmarks/report.py                    # from benchmarks/results/
    python benchmarks/report.py --results benchmarks/results/quick

Each table is preceded by the JSON it comes from, the command that wrote it and the load average
during the run, so the doc can be refreshed by pasting this output after a new ``make bench``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchlib import RESULTS, fmt

REPO = Path(__file__).resolve().parents[1]


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table; numbers right-aligned and formatted by :func:`benchlib.fmt`."""
    align = ["---:" if rows and isinstance(rows[0][i], (int, float)) else "---" for i in range(len(headers))]
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def source_line(path: Path, rec: dict[str, Any]) -> str:
    m = rec.get("machine", {})
    before, after = m.get("load_average_before"), m.get("load_average_after")
    load = f"; load average {before[0]:.1f} before, {after[0]:.1f} after" if before and after else ""
    threads = rec.get("torch_threads", rec.get("threads"))
    shown = path.resolve().relative_to(REPO) if path.resolve().is_relative_to(REPO) else path
    return (f"From `{shown}` (`{rec.get('command', '?')}`), torch "
            f"{rec.get('versions', {}).get('torch', rec.get('torch', '?'))}, {threads} threads{load}.")


def chamfer(rec: dict[str, Any]) -> str:
    return md_table(["case", "pairs", "points", "ours (s)", "dense cdist (s)", "speed-up", "dense mm (s)",
                     "speed-up", "max rel diff"],
                    [[r["name"], r["pairs"], r["points"], r["ours_s"], r["dense_s"], f"{r['speedup']:.0f}x",
                      r["dense_mm_s"], f"{r['speedup_vs_mm']:.0f}x", f"{r['max_rel_diff']:.1e}"]
                     for r in rec["results"]])


def train_step(rec: dict[str, Any]) -> str:
    def opt(x: float | None, spec: str) -> str:  # absent when the run had no packed reference
        return "-" if x is None else format(x, spec)

    table = md_table(["model", "batch", "variant", "params", "step (s)", "shapes/s", "vs packed",
                      "first step (s)", "grad-norm rel diff", "loss rel diff"],
                     [[r["size"], r["batch"], r["variant"], r["params"], r["step_s"], r["samples_per_s"],
                       opt(r["speedup_vs_packed"], ".2f") + ("x" if r["speedup_vs_packed"] is not None else ""),
                       r["first_step_s"], opt(r["grad_norm_rel_diff"], ".1e"), opt(r["loss_last_rel_diff"], ".1e")]
                      for r in rec["results"]])
    if "peak_rss_mb" in rec:
        table += f"\n\nPeak resident memory of the whole run: {rec['peak_rss_mb']:,.0f} MB."
    return table


def inference(rec: dict[str, Any]) -> str:
    rows = []
    for r in rec["results"]:
        th = r.get("threads", rec.get("torch_threads", "?"))
        rows.append([r["model"], r["points_per_part"], th, 1, 1000 * r["latency_batch1_median_s"],
                     1 / r["latency_batch1_median_s"]])
        rows += [[r["model"], r["points_per_part"], th, t["batch"], 1000 * t["median_s"], t["shapes_per_s"]]
                 for t in r["throughput"]]
    return md_table(["model", "points per part", "threads", "batch", "ms per batch", "shapes/s"], rows)


def build(rec: dict[str, Any]) -> str:
    table = md_table(["source", "workers", "shapes", "parts", "points per part", "wall (s)", "shapes/s"],
                     [[r["source"], r["workers"], r["shapes"], r["parts"], r["points_per_part"], r["wall_s"],
                       r["shapes_per_s"]] for r in rec["results"]])
    return "\n".join([table, *(f"\n{n}" for n in rec.get("notes", []))])


def ceiling(rec: dict[str, Any]) -> str:
    mm = md_table(["matmul", "dtype", "threads", "ms", "GFLOP/s"],
                  [[r["shape"], r.get("dtype", "float32"), r["threads"], 1000 * r["median_s"], r["gflops"]]
                   for r in rec["matmul"]])

    def share(m: dict[str, Any], key: str) -> str:
        return "-" if m.get(key) is None else f"{100 * m[key]:.1f} %"

    models = md_table(["model", "step", "points per part", "fwd GFLOP / sample", "fwd+bwd GFLOP / sample",
                       f"step at batch {rec['models'][0]['batch']} (s)", "achieved GFLOP/s", "of fp32 ceiling",
                       "of bf16 ceiling"],
                      [[m["size"], m.get("variant", "packed"), m["points_per_part"],
                        m["flops_forward_per_sample"] / 1e9, m["flops_forward_backward_per_sample"] / 1e9,
                        m["step_s"], m["achieved_gflops"],
                        share(m, "fraction_of_ceiling"), share(m, "fraction_of_bf16_ceiling")] for m in rec["models"]])
    return f"{mm}\n\n{models}"


def scaling(rec: dict[str, Any]) -> str:
    order = {"parts": 0, "points": 1, "batch": 2}
    rows = sorted(rec["results"], key=lambda r: (order[r["sweep"]], r[r["sweep"]]))
    return md_table(["swept", "parts per shape", "points per part", "batch", "step (s)", "µs per point"],
                    [[r["sweep"], r["parts"], r["points"], r["batch"], r["step_s"], r["us_per_point"]]
                     for r in rows])


def evaluate(rec: dict[str, Any]) -> str:
    return md_table(["predictor", "shapes", "parts", "wall (s)", "shapes/s", "PA", "SCD x1e3"],
                    [[r["predictor"], r["shapes"], r["parts"], r["median_s"], r["shapes_per_s"], r["PA"], r["SCD"]]
                     for r in rec["results"]])


def gpu_check(rec: dict[str, Any]) -> str:
    checks = md_table(["model", "value", "CPU", "CUDA", "rel diff", "ok"],
                      [[c["size"], c["value"], c["cpu"], c["device"], f"{c['rel_diff']:.1e}",
                        "yes" if c["ok"] else "NO"] for c in rec["checks"]])
    train = md_table(["model", "batch", "variant", "step (s)", "shapes/s"],
                     [[t["size"], t["batch"], t["variant"], t["step_s"], t["samples_per_s"]]
                      for t in rec["train_step"]])
    return f"Device: {rec['device']}.\n\n{checks}\n\n{train}\n\n{inference({'results': rec['inference']})}"


TABLES: dict[str, Callable[[dict[str, Any]], str]] = {
    "chamfer": chamfer, "train_step": train_step, "inference": inference, "evaluate": evaluate,
    "build": build, "ceiling": ceiling, "scaling": scaling, "gpu_check": gpu_check,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--only", nargs="+", choices=list(TABLES), default=list(TABLES))
    args = parser.parse_args(argv)
    for name in args.only:
        path = args.results / f"{name}.json"
        print(f"### {name}\n")
        if not path.is_file():
            print(f"(no {path}: not measured yet)\n")
            continue
        rec = json.loads(path.read_text())
        try:
            body = TABLES[name](rec)
        except KeyError as e:
            raise SystemExit(f"{path}: not in the format this report reads (missing {e})") from None
        print(f"{source_line(path, rec)}\n\n{body}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
