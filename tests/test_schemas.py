import json
import subprocess
import sys

import pytest
from pydantic import ValidationError

from shapegrasp.schemas import MESSAGES, Pose, RunRequest, Timing, TriangleMesh


def test_pose_accepts_a_unit_quaternion_xyzw_and_refuses_others():
    pose = Pose(position=(0.1, 0.0, 0.2), orientation=(0.0, 0.0, 0.7071068, 0.7071068))
    rotated_x = pose.matrix()[:3, :3] @ [1.0, 0.0, 0.0]
    assert rotated_x == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)
    with pytest.raises(ValidationError, match=r"quaternion norm is 2\.000000"):
        Pose(orientation=(0.0, 0.0, 0.0, 2.0))


def test_run_request_names_each_bad_field():
    with pytest.raises(ValidationError) as error:
        RunRequest(object="", gripper="shovel", max_iters=0, sources=[], seed=-1)
    bad = {e["loc"][0] for e in error.value.errors()}
    assert bad == {"object", "gripper", "max_iters", "sources", "seed"}
    assert "unknown gripper 'shovel'" in str(error.value)


def test_run_request_refuses_repeated_sources_and_nan_positions():
    with pytest.raises(ValidationError, match="sources repeat"):
        RunRequest(object="a.obj", sources=["visual", "visual"])
    with pytest.raises(ValidationError, match="object_position"):
        RunRequest.model_validate_json('{"object": "a.obj", "object_position": [NaN, 0]}')


def test_unknown_fields_are_refused_rather_than_ignored():
    with pytest.raises(ValidationError, match="max_iter\n  Extra inputs are not permitted"):
        RunRequest.model_validate({"object": "a.obj", "max_iter": 3})


def test_mesh_faces_must_index_existing_vertices():
    with pytest.raises(ValidationError, match="face indices span"):
        TriangleMesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 3]])


def test_timing_keeps_per_stage_entries_beside_total():
    timing = Timing.model_validate({"total_s": 2.5, "plan_s": 1.0, "complete_s": 1.2})
    assert json.loads(timing.model_dump_json()) == {
        "total_s": 2.5,
        "plan_s": 1.0,
        "complete_s": 1.2,
    }
    with pytest.raises(ValidationError, match="plan_s"):
        Timing.model_validate({"total_s": 1.0, "plan_s": -1.0})


def test_schemas_export_writes_a_valid_json_schema_for_every_message(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "shapegrasp", "schemas", "export", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert f"wrote {len(MESSAGES)} JSON Schema files" in result.stdout
    cloud = json.loads((tmp_path / "PointCloud.schema.json").read_text())
    points = cloud["properties"]["points"]
    assert points["required"] == ["dtype", "shape", "data"]
    assert cloud["additionalProperties"] is False
    names = {f"{m.__name__}.schema.json" for m in MESSAGES}
    assert {p.name for p in tmp_path.iterdir()} == {*names, "operations.json"}
    table = json.loads((tmp_path / "operations.json").read_text())
    segment = next(op for op in table["operations"] if op["key"].endswith("perception/segment"))
    assert (segment["request"], segment["reply"]) == ("SegmentRequest", "SegmentResult")
    assert {f"{op['request']}.schema.json" for op in table["operations"]} <= names
