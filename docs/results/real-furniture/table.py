"""Print the Markdown tables of docs/results/real-furniture/README.md from ``evaluate`` reports.

    python docs/results/real-furniture/table.py LABEL=EVAL_DIR...

One row per report in the overall table (updates of the evaluated checkpoint when it records
them, after those of the weights it was trained on from: ``6,500 + 2,000``; PA, CA, SR, SCD (the
report's x1e3 units), PA for <=10 and >10 parts), then PA per category.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from spaformer.engine.checkpoint import CheckpointError
from spaformer.engine.weights import lineage_records, resolve_weights


def _updates(predictor: str) -> str:
    try:  # a checkpoint directory or the name of shipped weights
        meta = resolve_weights(predictor) / "checkpoint.json"
    except CheckpointError:
        return "–"
    if not meta.is_file():  # a run directory: the report does not say which checkpoint
        return "–"
    # these weights, then those they came from
    steps = [record.get("step") for record in lineage_records(json.loads(meta.read_text()))]
    if not all(isinstance(s, int) for s in steps):
        return "–"
    return " + ".join(f"{s:,}" for s in reversed(steps))  # oldest first: 6,500 + 2,000


def main(specs: list[str]) -> None:
    reports = []
    for spec in specs:
        label, _, path = spec.partition("=")
        reports.append((label, json.loads((Path(path) / "metrics.json").read_text())))
    print("| model | updates | PA % | CA % | SR % | SCD ×1e3 | PA ≤10 parts | PA >10 parts |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for label, doc in reports:
        s = doc["summary"]
        o, by = s["overall"], s["by_parts"]
        small, large = (by.get(k, {}).get("PA") for k in ("<=10", ">10"))
        print(f"| {label} | {_updates(doc['meta']['predictor'])} | {o['PA']:.2f} | {o['CA']:.2f} | {o['SR']:.2f} | "
              f"{o['SCD']:.2f} | {'–' if small is None else f'{small:.1f}'} | "
              f"{'–' if large is None else f'{large:.1f}'} |")
    cats = sorted({c for _, doc in reports for c in doc["summary"]["per_category"]})
    print()
    print("| model | " + " | ".join(cats) + " |")
    print("|---|" + "---:|" * len(cats))
    first = reports[0][1]["summary"]["per_category"]
    print("| objects | " + " | ".join(str(first.get(c, {}).get("shapes", "–")) for c in cats) + " |")
    for label, doc in reports:
        per = doc["summary"]["per_category"]
        print(f"| {label} | " + " | ".join(f"{per[c]['PA']:.1f}" if c in per else "–" for c in cats) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
