"""The command line answers help, version and argument errors without loading torch, scipy or trimesh,
its mirrored constants agree with their homes, and shared flags behave the same in every command."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from spaformer.cli import build_parser, main
from spaformer.cli import options as opt

HEAVY = ("torch", "scipy", "trimesh", "numpy")


def _subcommands() -> list[list[str]]:
    """Every subcommand path, e.g. ['data', 'show'], read from the parser itself."""
    import argparse

    def walk(parser: argparse.ArgumentParser, prefix: list[str]) -> list[list[str]]:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            return [prefix]
        return [path for name, p in subs[0].choices.items() for path in walk(p, [*prefix, name])]

    return walk(build_parser(), [])


def test_help_version_and_argument_errors_import_nothing_heavy():
    commands = [["--help"], ["--version"], ["bogus"], *([*c, "--help"] for c in _subcommands()),
                ["evaluate", "ckpt", "--device", "gpu"], ["assemble", "ckpt", "a.obj"],
                ["data", "partnet", "root", "--stats", "s", "--out", "o", "--points", "x"]]
    code = ("import json, sys\nfrom spaformer.cli import main\nrcs = []\n"
            f"for argv in {commands!r}:\n"
            "    try:\n        rcs.append(main(argv))\n    except SystemExit as e:\n        rcs.append(e.code)\n"
            f"print(json.dumps([rcs, [m for m in {HEAVY!r} if m in sys.modules]]), file=sys.stderr)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    rcs, loaded = json.loads(res.stderr.strip().splitlines()[-1])
    assert loaded == []
    assert rcs[:2] == [0, 0] and rcs[2] == 2 and rcs[-3:] == [2, 2, 2]
    assert len(_subcommands()) >= 16  # every subcommand's --help was among them


def test_mirrored_constants_agree_with_their_homes():
    from spaformer.data.importers.shapeassembly.importer import CATEGORIES, REPORT_NAME
    from spaformer.data.orders import DEFAULT_ORDER, ORDER_PATTERNS
    from spaformer.data.record import DEFAULT_MAX_PARTS, DEFAULT_POINTS_PER_PART
    from spaformer.data.synthetic.presets import PRESETS
    from spaformer.engine.evaluator import DEFAULT_BATCH_SIZE
    from spaformer.scoring.predictors import PREDICTOR_NAMES

    assert (opt.ORDER_PATTERNS, opt.DEFAULT_ORDER) == (tuple(ORDER_PATTERNS), DEFAULT_ORDER)
    assert opt.DEFAULT_EVAL_BATCH_SIZE == DEFAULT_BATCH_SIZE and opt.PREDICTOR_NAMES == tuple(PREDICTOR_NAMES)
    assert (opt.DEFAULT_MAX_PARTS, opt.DEFAULT_POINTS_PER_PART) == (DEFAULT_MAX_PARTS, DEFAULT_POINTS_PER_PART)
    assert opt.SYNTH_PRESETS == tuple(PRESETS) and opt.SHAPEASSEMBLY_CATEGORIES == dict(CATEGORIES)
    from spaformer.cli.data_shapeassembly import REPORT_NAME as CLI_REPORT_NAME

    assert CLI_REPORT_NAME == REPORT_NAME


@pytest.mark.parametrize("argv", [["train", "quickstart"], ["evaluate", "ckpt"], ["assemble", "ckpt", "a.obj",
                                  "--out", "o"], ["demo"], ["quickstart"]])
def test_device_is_auto_everywhere_and_a_bad_one_is_a_one_line_error(argv, capsys):
    assert build_parser().parse_args(argv).device == "auto"
    assert build_parser().parse_args([*argv, "--device", "cuda:1"]).device == "cuda:1"
    with pytest.raises(SystemExit) as e:
        main([*argv, "--device", "gpu"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'gpu' is not a device" in err and "auto, cpu, cuda, cuda:N" in err


def test_every_positional_argument_has_help():
    import argparse

    def walk(parser: argparse.ArgumentParser, name: str):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sub_name, p in a.choices.items():
                    yield from walk(p, f"{name} {sub_name}")
            elif not a.option_strings:
                yield name, a

    missing = [f"{name}: {a.dest}" for name, a in walk(build_parser(), "spaformer") if not a.help]
    assert missing == []


@pytest.mark.parametrize("argv", [["data", "partnet", "R", "--stats", "S", "--out", "O"], ["evaluate", "x"]])
def test_categories_are_comma_separated(argv, capsys):
    assert build_parser().parse_args([*argv, "--categories", "Chair, Table,Chair"]).categories == ("Chair", "Table")
    with pytest.raises(SystemExit):  # the old space-separated form is refused, not half-read
        main([*argv, "--categories", "Chair", "Table"])
    assert "unrecognized arguments: Table" in capsys.readouterr().err


def test_no_progress_is_accepted_by_every_command_with_a_bar():
    for argv in (["train", "quickstart"], ["quickstart"], ["evaluate", "x"], ["data", "synth"],
                 ["data", "meshes", "R", "--out", "O"], ["data", "import-dgl", "R", "--out", "O"],
                 ["data", "shapeassembly", "P", "--out", "O"]):
        assert build_parser().parse_args([*argv, "--no-progress"]).no_progress is True


def test_train_flags_become_config_overrides():
    from spaformer.cli.train import cli_overrides

    args = build_parser().parse_args(["train", "quickstart", "--device", "cpu", "--no-progress"])
    assert cli_overrides(args) == ["train.device=cpu", "train.progress=false"]
    assert cli_overrides(build_parser().parse_args(["train", "quickstart"])) == []


def test_a_list_override_without_brackets_names_the_key_and_the_fix(capsys):
    assert main(["train", "quickstart", "model.pointnet_widths=16,32"]) == 1
    err = capsys.readouterr().err.strip()
    assert "model.pointnet_widths" in err and "model.pointnet_widths=[16,32]" in err and "\n" not in err
