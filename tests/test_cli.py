"""The command line: its table of subcommands, and what it says of a bad argument."""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from shapegrasp.app.bench import BENCH_URDFS, OBJECT_SETS, objects_of
from shapegrasp.app.cli import COMMANDS, build_parser
from shapegrasp.services.completion.household import HOUSEHOLD, names


def test_every_subcommand_of_the_parser_runs_through_the_table():
    parser = build_parser()
    [subcommands] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(subcommands.choices) == set(COMMANDS)


def test_cli_run_with_a_missing_object_says_so_without_a_traceback(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "run",
            "--object",
            str(tmp_path / "nope.obj"),
            "--data-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "does not exist" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    ("option", "words"),
    [
        (["--against", "nothing"], "nothing holds no bench runs"),
        (["--gripper", "robotiq"], "gripper: Value error, unknown gripper 'robotiq'"),
        (["--runs", "0"], "runs must be at least 1, not 0"),
        (["--max-iters", "0"], "max_iters: Input should be greater than or equal to 1"),
    ],
)
def test_cli_bench_with_a_bad_option_names_it_before_it_starts_anything(tmp_path, option, words):
    bottle = Path(__file__).parents[1] / "shapegrasp" / "assets" / "objects" / "bottle.obj"
    command = [sys.executable, "-m", "shapegrasp", "bench", "--objects", str(bottle)]
    result = subprocess.run(
        [*command, "--out", "bench", *option],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert result.returncode == 2
    assert words in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "bench").exists()


def test_a_bench_object_set_stands_for_the_held_out_objects_it_names():
    found = objects_of(["household-test", "urdfs-test", "mine.obj"])
    assert found[:15] == [HOUSEHOLD / f"{name}.ply" for name in names("test")]
    assert [path.stem for path in found[15:20]] == [str(i) for i in BENCH_URDFS]
    assert all(path.is_file() for path in found[:20])
    assert found[20:] == [Path("mine.obj")]
    assert not {path.stem for path in objects_of(["household-train"])} & set(names("test"))
    assert objects_of(["household-tests"]) == [Path("household-tests")]  # a file, then
    bench_help = " ".join(
        build_parser()._subparsers._group_actions[0].choices["bench"].format_help().split()
    )
    assert all(name in bench_help for name in OBJECT_SETS)
