"""The bench's tables: what each attempt counts as."""

from __future__ import annotations

from shapegrasp.schemas import IterationRecord
from shapegrasp.tables import outcome


def test_a_held_attempt_counts_as_held_even_when_the_closing_hand_touched_nothing():
    caught = IterationRecord(iteration=1, grasp_success=True, contact=False)
    assert outcome(caught) == "held"
    assert outcome(IterationRecord(iteration=1, grasp_success=False)) == "no feasible grasp"
