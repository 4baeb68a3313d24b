"""``spaformer benchmark SUITE``: run a named suite of experiments (train + evaluate) and report.

    spaformer benchmark --list
    spaformer benchmark paper-ablations-quick [--out DIR] [--data DIR] [--only NAME,...] [KEY=VALUE ...]
    spaformer benchmark path/to/my-suite.yaml budget.updates=200 budget.seeds=[0]
    spaformer benchmark paper-ablations-quick --report-only

A suite is a YAML file (docs/benchmarks.md); ``budget.*`` / ``encoder.*`` overrides change the
suite's budget and part encoder, the other ``section.key=value`` overrides every run's config.
Resumable: run the same command again after an interruption; finished runs are skipped, an
interrupted one resumes from its last checkpoint. One line of progress per run and seed; the
report (``DIR/report/``: README.md tables, results.json, PNG charts) is rewritten at the end.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "benchmark",
        help="run a named suite of experiments (train + evaluate, resumable) and write its report",
        description="Run every experiment of a suite (train each seed, then evaluate on the test split) into "
        "DIR/runs/<run>/seed-<s>, one progress line per run and seed, then write DIR/report/ (Markdown tables "
        "of mean ± std over seeds with ties marked, laid out like the paper's; learning curves; results.json "
        "with every number). Rerun the same command to resume: finished runs are skipped, interrupted ones "
        "resume. See docs/benchmarks.md.",
    )
    p.add_argument("suite", nargs="?", metavar="SUITE", help="suite name (see --list) or a suite .yaml file")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                   help="budget.KEY / encoder.KEY change the suite (e.g. budget.updates=200 budget.seeds=[0]); "
                        "other dotted overrides apply to every run's config, e.g. train.threads=2")
    p.add_argument("--list", action="store_true", help="list the suites and exit")
    p.add_argument("--out", metavar="DIR", help="suite directory (default: runs/benchmarks/SUITE)")
    p.add_argument("--data", metavar="DIR",
                   help="dataset directory for every run (default for the shapeassembly-* suites: "
                        "data/shapeassembly[-quick], which you build; for other -quick suites: the "
                        "synthetic quickstart set, built if missing; for the others: each config's "
                        "data.path)")
    p.add_argument("--only", metavar="NAME,...", help="run only these runs of the suite (comma-separated)")
    p.add_argument("--report-only", action="store_true",
                   help="do not train; rewrite the report from the runs that exist")
    p.add_argument("--verbose", action="store_true", help="also print the trainer's line per epoch")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spaformer.engine.suites import get_suite, run_suite, split_overrides, suite_listing, write_report

    if args.list:
        print(suite_listing())
        return 0
    if not args.suite:
        raise ValueError("name a suite (spaformer benchmark --list shows them)")
    suite_overrides, run_overrides = split_overrides(args.overrides)
    suite = get_suite(args.suite).with_overrides(suite_overrides)
    suite_dir = Path(args.out) if args.out else Path("runs") / "benchmarks" / suite.name
    from spaformer.safety import check_output_path

    check_output_path(suite_dir, "--out")  # never the current directory, the package, ... (issue 16)
    only = [n for n in (args.only or "").split(",") if n]
    command = "spaformer benchmark " + shlex.join(sys.argv[2:] if sys.argv[1:2] == ["benchmark"] else
                                                   [args.suite, *args.overrides])
    failed = 0
    if not args.report_only:
        overrides = list(run_overrides)
        data = args.data
        if data is None and suite.data:
            if not (Path(suite.data) / "meta.json").is_file():
                from spaformer import safety

                what = safety.what_is(suite.data)
                why = ("which does not exist" if what == "does not exist" else "which holds no meta.json"
                       if what == "is a directory" else f"which {what}, not a dataset directory")
                raise FileNotFoundError(f"suite {suite.name!r} runs on {suite.data}, {why} (or give --data DIR); "
                                        f"{suite.data_hint}")
            data = suite.data
        if data is None and suite.quick:
            from spaformer.data.synthetic.presets import default_dataset_dir, ensure_quickstart_dataset

            data = str(ensure_quickstart_dataset(default_dataset_dir()))
        if data is not None:
            overrides.insert(0, f"data.path={data}")
        epoch_log = (lambda s: print("    " + s, flush=True)) if args.verbose else None
        outcomes = run_suite(suite, suite_dir, only=only or None, overrides=overrides,
                             log=lambda s: print(s, flush=True), epoch_log=epoch_log)
        failed = sum(o.status == "failed" for o in outcomes)
    if args.report_only:  # keep the command that trained the runs, when an earlier report has it
        previous = suite_dir / "report" / "results.json"
        if previous.is_file():
            command = json.loads(previous.read_text()).get("command") or command
    report = write_report(suite, suite_dir, command=command)
    print(f"report: {report / 'README.md'} (and results.json, PNG charts)")
    if failed:
        print(f"spaformer benchmark: {failed} run(s) failed; see the lines above", file=sys.stderr)
        return 1
    return 0
