"""The documents show the key space, the command line and the REST API as the code has them."""

from __future__ import annotations

from pathlib import Path

import pytest

from shapegrasp.app.contract import BLOCK, TABLES, refreshed, stale
from shapegrasp.evaluation.report import AREAS

ROOT = Path(__file__).resolve().parents[1]


DOCUMENTS = {
    "README.md": {"keys", "ros-topics", "cli", "rest", *(f"results-{area}" for area in AREAS)},
    "docs/design.md": {"keys", "ros-topics", "cli", "rest"},
    "docs/results.md": {"results"},
    "docs/ros2.md": {"ros-topics"},
}


@pytest.mark.parametrize("document", sorted(DOCUMENTS))
def test_each_document_holds_its_generated_tables_as_the_code_makes_them(document: str) -> None:
    path = ROOT / document
    names = {match.group(2) for match in BLOCK.finditer(path.read_text())}
    assert names == DOCUMENTS[document]
    assert stale(path) == [], f"{document}: run `make docs`"


def test_every_table_is_in_some_document() -> None:
    assert set(TABLES) == set().union(*DOCUMENTS.values())


def test_the_design_tables_name_every_key_command_and_endpoint() -> None:
    design = (ROOT / "docs/design.md").read_text()
    for needle in ("`shapegrasp/planner/prepare`", "`shapegrasp bench ", "`POST /runs`"):
        assert needle in design


def test_a_block_of_an_unknown_table_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match="no generated table 'gpus'"):
        refreshed("<!-- generated: gpus -->\n<!-- end generated -->")
