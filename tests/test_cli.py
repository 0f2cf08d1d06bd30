"""The command line's table of subcommands."""

import argparse

from shapegrasp.cli import COMMANDS, build_parser


def test_every_subcommand_of_the_parser_runs_through_the_table():
    parser = build_parser()
    [subcommands] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(subcommands.choices) == set(COMMANDS)
