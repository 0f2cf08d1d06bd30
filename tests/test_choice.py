"""How an attempt's choice speaks of the robot's refusals: like refusals count together, and a
note of many stays within what the run record holds."""

from shapegrasp.schemas import IterationRecord
from shapegrasp.services.orchestrator.choice import RobotChecks, refusal_kind


def test_refusals_differing_only_in_figures_or_links_are_one_kind():
    touching = (
        "the arm at the pre-grasp pose would touch table (lbr_iiwa_link_5), table (lbr_iiwa_link_6)"
    )
    assert refusal_kind(touching) == "the arm at the pre-grasp pose would touch table"
    beyond = (
        "the arm cannot reach the grasp pose: its wrist would stand 71 mm beyond the arm's span"
    )
    assert refusal_kind(beyond) == "the arm cannot reach the grasp pose"
    outside = "palm position [0.9, 0.0, 0.1] is outside the workspace"
    assert refusal_kind(outside) == "palm position is outside the workspace"
    assert len(refusal_kind("the hand would " + "stop " * 100)) == 100  # a robot's own words


def test_a_note_of_hundreds_of_refusals_of_many_kinds_fits_the_record():
    checks = RobotChecks(run=None)  # its refusals as the robot gave them; no robot is asked
    for i in range(300):
        pose = "pre-grasp" if i % 2 else "grasp"
        body = f"object mesh_{i % 7}" if i % 3 else "table"
        checks.reasons[(i,)] = f"the arm at the {pose} pose would touch {body} (lbr_iiwa_link_{i})"
    note = "no feasible grasp: 0 of 12 simulated candidates held the object"
    note += checks.said()
    assert note.count(" × ") == 3 and "of 13 other kinds" in note
    record = IterationRecord(iteration=1, note=note, replanned=f"{note}; then {note}")
    assert record.note == note
