"""Print the tables of docs/results/order/README.md from the metrics.json files of measure.sh.

    .venv/bin/python docs/results/order/table.py OUT_DIR synthetic furniture
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

MODES = ("diagonal", "predicted", "search4", "refine", "input", "refine_from_input", "orderfree")


def main(out: Path, names: list[str]) -> None:
    print("| set | order | shapes | PA % | SR % | CA % | Kendall tau | exact match % | s/shape |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    per_cat: dict[str, dict[str, dict]] = {}
    for name in names:
        for mode in MODES:
            f = out / f"{name}-{mode}" / "metrics.json"
            if not f.is_file():
                continue
            doc = json.loads(f.read_text())
            o, meta = doc["summary"]["overall"], doc["meta"]
            scores = meta.get("order_scores") or {}
            tau = scores.get("overall", {}).get("kendall_tau", 1.0 if mode == "diagonal" else None)
            exact = scores.get("overall", {}).get("exact_match", 100.0 if mode == "diagonal" else None)
            print(f"| {name} | {mode} | {o['shapes']} | {o['PA']:.2f} | {o['SR']:.2f} | {o['CA']:.2f} | "
                  f"{'–' if tau is None else f'{tau:.3f}'} | {'–' if exact is None else f'{exact:.1f}'} | "
                  f"{meta['seconds'] / o['shapes']:.4f} |")
            if mode == "predicted":
                per_cat[name] = {c: {"order": scores["per_category"][c], "pose": doc["summary"]["per_category"][c]}
                                 for c in scores.get("per_category", {})}
            if mode == "diagonal":
                per_cat.setdefault(f"{name}:gt", {}).update(
                    {c: v for c, v in doc["summary"]["per_category"].items()})
    for name in names:
        if name not in per_cat:
            continue
        gt = per_cat.get(f"{name}:gt", {})
        print(f"\n{name}, per category (predicted order vs GT diagonal):\n")
        print("| category | shapes | Kendall tau | exact match % | PA % predicted | PA % GT diagonal |")
        print("|---|---:|---:|---:|---:|---:|")
        for c, v in sorted(per_cat[name].items()):
            tau = v["order"]["kendall_tau"]
            gt_pa = gt.get(c, {}).get("PA", float("nan"))
            print(f"| {c} | {v['order']['shapes']} | {'–' if tau is None else f'{tau:.3f}'} | "
                  f"{v['order']['exact_match']:.1f} | {v['pose']['PA']:.2f} | {gt_pa:.2f} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2:])
