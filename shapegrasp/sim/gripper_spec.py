"""Finding and reading gripper specs: built-in names or the path of a spec file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from shapegrasp import ASSETS
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import BUILTIN_GRIPPERS, GripperSpec

GRIPPERS = ASSETS / "grippers"


@dataclass(frozen=True)
class ResolvedGripper:
    """A validated spec and the absolute path of its URDF."""

    spec: GripperSpec
    urdf: Path


def resolve_gripper(reference: str) -> ResolvedGripper:
    """`robotiq_2f85`, `barrett`, or a spec file path → its spec, or InvalidRequest saying why."""
    path = (
        GRIPPERS / reference / "gripper.json" if reference in BUILTIN_GRIPPERS else Path(reference)
    )
    if not path.is_file():
        raise InvalidRequest(
            f"unknown gripper {reference!r}: not one of {list(BUILTIN_GRIPPERS)} and no spec "
            "file there"
        )
    try:
        spec = GripperSpec.model_validate_json(path.read_bytes())
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, f"gripper spec {path.name!r}") from None
    urdf = (path.parent / spec.urdf).resolve()
    if not urdf.is_file():
        raise InvalidRequest(f"gripper spec {path.name!r} names a URDF that does not exist: {urdf}")
    return ResolvedGripper(spec, urdf)
