"""The documents' tables, made from the code and the benches' reports: the key space, the
command line, the REST API, and the current results (`evaluation.report`).

README.md, docs/design.md and docs/results.md hold each table between two markers,

    <!-- generated: keys -->
    ...
    <!-- end generated -->

and `make docs` (`python -m shapegrasp.app.contract FILE...`) writes them anew;
`tests/test_contract.py` fails when a file and the code differ, so the documents cannot drift
from what runs.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path

from shapegrasp.evaluation import report
from shapegrasp.platform import keys
from shapegrasp.ros2.names import ros_topic_table

BLOCK = re.compile(r"(<!-- generated: ([\w-]+) -->\n).*?(<!-- end generated -->)", re.S)


def cli_table() -> str:
    """Every `shapegrasp` command with its synopsis and what it does."""
    from shapegrasp.app.cli import build_parser

    parser = build_parser()
    (commands,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {choice.dest: choice.help for choice in commands._choices_actions}
    lines = ["| command | does |", "|---|---|"]
    for name, command in commands.choices.items():
        if isinstance(command, argparse.ArgumentParser):
            synopsis = " ".join(command.format_usage().split()).removeprefix("usage: ")
            synopsis = synopsis.replace(" [-h]", "")
            lines.append(f"| `{_cell(synopsis)}` | {_cell(helps.get(name) or '')} |")
    return "\n".join(lines) + "\n"


def rest_table() -> str:
    """Every REST endpoint with what it does and the statuses it answers, from the OpenAPI."""
    from shapegrasp.services.orchestrator.api import create_app

    lines = ["| endpoint | does | answers |", "|---|---|---|"]
    for path, operations in create_app().openapi()["paths"].items():
        for method, operation in operations.items():
            does = (operation.get("description") or operation["summary"]).split("\n\n")[0]
            statuses = ", ".join(sorted(operation["responses"]))
            lines.append(f"| `{method.upper()} {path}` | {_cell(does)} | {statuses} |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[], str]] = {
    "keys": keys.key_space_table,
    "ros-topics": ros_topic_table,
    "cli": cli_table,
    "rest": rest_table,
    **{
        f"results-{area}": lambda area=area: report.headline(area, report.load())
        for area in report.AREAS
    },
    "results": lambda: report.full(report.load()),
}


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def refreshed(text: str) -> str:
    """`text` with every generated block made anew; ValueError naming an unknown block."""

    def table(match: re.Match[str]) -> str:
        name = match.group(2)
        if name not in TABLES:
            raise ValueError(f"no generated table {name!r}; there are {sorted(TABLES)}")
        return match.group(1) + TABLES[name]() + match.group(3)

    return BLOCK.sub(table, text)


def stale(path: Path) -> list[str]:
    """The names of the generated blocks of `path` that differ from the code."""
    blocks = BLOCK.finditer(path.read_text())
    return [block.group(2) for block in blocks if block.group(0) != refreshed(block.group(0))]


def write(paths: list[Path]) -> list[Path]:
    """Write every generated block of `paths` anew; returns the files that changed."""
    changed = []
    for path in paths:
        text = path.read_text()
        if (fresh := refreshed(text)) != text:
            path.write_text(fresh)
            changed.append(path)
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m shapegrasp.app.contract", description="write the generated tables anew"
    )
    parser.add_argument("files", nargs="+", type=Path, help="Markdown files with generated blocks")
    for path in write(parser.parse_args(argv).files):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
