"""Camera files (`--camera`): where a camera was and how it projects, in the frame of a cloud.

JSON in the frame of the cloud (z up, table top at z = 0), one of two forms:

- look-at: `{"eye": [x, y, z], "target": [x, y, z], "fov_deg": F, "width": W, "height": H}`,
  F the vertical field of view in degrees; up is +z, square pixels, the principal point at
  the image centre — the simulated table camera's conventions (`shapegrasp.sim.world`);
- matrices: `{"K": 3×3 intrinsics, "pose": 4×4, "width": W, "height": H}`, `pose` mapping
  the OpenCV optical frame (x right, y down, z forward) into the cloud's frame.

`write_camera` writes the matrix form, so that a camera saved beside a cloud reads back as
the same `CameraView`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, CameraView, Pose
from shapegrasp.schemas.camera import CameraPlacement, LookAtCamera, Matrix, MatrixCamera
from shapegrasp.schemas.geometry import optical_pose, vertical

ROTATION_TOLERANCE = 1e-3
"""how far from orthonormal (‖RᵀR − I‖) the rotation of a `pose` may be"""
EXACT = 1e-9
"""how far from 0 or 1 the fixed entries of K and of the pose's last row may be"""
LOOK_AT = ("eye", "target", "fov_deg")
MATRICES = ("K", "pose")


def read_camera(path: Path) -> CameraView:
    """The camera of a camera file; InvalidRequest naming the problem for a bad one."""
    return camera_view(*_placement_of(path))


def read_placement(path: Path) -> CameraPlacement:
    """A camera file's content, checked to be a camera (for a request that carries it)."""
    placement, what = _placement_of(path)
    camera_view(placement, what)
    return placement


def _placement_of(path: Path) -> tuple[CameraPlacement, str]:
    what = f"camera file {str(path)!r}"
    if not path.is_file():
        raise InvalidRequest(f"{what} does not exist")
    try:
        data = json.loads(path.read_text(), parse_constant=_not_json)
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise InvalidRequest(f"{what} is not readable JSON: {error}") from None
    return parse_placement(data, what), what


def parse_camera(data: object, what: str = "camera") -> CameraView:
    """The camera of a look-at or matrix camera object (see the module's docstring)."""
    return camera_view(parse_placement(data, what), what)


def parse_placement(data: object, what: str = "camera") -> CameraPlacement:
    """The look-at or matrix form that `data` holds, not yet checked to be a camera."""
    if not isinstance(data, dict):
        raise InvalidRequest(f"{what} must hold a JSON object, not {type(data).__name__}")
    look_at = [k for k in LOOK_AT if k in data]
    matrices = [k for k in MATRICES if k in data]
    if look_at and matrices:
        raise InvalidRequest(
            f"{what} mixes a look-at camera ({', '.join(look_at)}) with matrices "
            f"({', '.join(matrices)}): give one form"
        )
    if not look_at and not matrices:
        raise InvalidRequest(
            f"{what} is neither a look-at camera (eye, target, fov_deg, width, height) nor "
            "matrices (K, pose, width, height)"
        )
    try:
        return (LookAtCamera if look_at else MatrixCamera).model_validate(data)
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, what) from None


def camera_view(placement: CameraPlacement, what: str = "camera") -> CameraView:
    """The camera a look-at or matrix placement describes; InvalidRequest naming what is not
    a camera (eye on target, looking straight down, K with skew, a pose that is not rigid)."""
    if isinstance(placement, LookAtCamera):
        return _look_at(placement, what)
    return _matrices(placement, what)


def camera_matrices(view: CameraView) -> MatrixCamera:
    """The matrix form of `view`."""
    k = view.intrinsics
    return MatrixCamera(
        K=[[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        pose=view.pose.matrix().tolist(),
        width=k.width,
        height=k.height,
    )


def write_camera(view: CameraView, path: Path) -> Path:
    """`view` as a camera file of the matrix form."""
    path.write_text(camera_matrices(view).model_dump_json(indent=2) + "\n")
    return path


def _not_json(constant: str) -> float:
    raise ValueError(f"{constant} is not a JSON number")


def _look_at(camera: LookAtCamera, what: str) -> CameraView:
    eye, target = np.array(camera.eye), np.array(camera.target)
    forward = target - eye
    if np.linalg.norm(forward) < 1e-6:
        raise InvalidRequest(f"{what}: eye and target are the same point", ["eye", "target"])
    if vertical(forward):
        raise InvalidRequest(
            f"{what}: the camera looks straight up or down, where up = +z leaves its image axes "
            "undefined; give K and pose instead",
            ["eye", "target"],
        )
    try:  # a field of view or eye so extreme that the focal length or pose overflows
        fov = CameraIntrinsics.from_field_of_view(camera.width, camera.height, camera.fov_deg)
        return CameraView(intrinsics=fov, pose=optical_pose(eye, target))
    except (ValueError, ArithmeticError) as error:
        raise InvalidRequest(
            f"{what}: no camera has this eye, target and field of view ({error})",
            ["eye", "target", "fov_deg"],
        ) from None


def _matrices(camera: MatrixCamera, what: str) -> CameraView:
    k = _square(camera.K, 3, "K", what)
    if abs(k[0, 1]) > EXACT or abs(k[1, 0]) > EXACT:
        raise InvalidRequest(
            f"{what}: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {k.tolist()}",
            ["K"],
        )
    if np.any(np.abs(k[2] - [0.0, 0.0, 1.0]) > EXACT):
        raise InvalidRequest(
            f"{what}: the last row of K must be [0, 0, 1], got {k[2].tolist()}", ["K"]
        )
    pose = _square(camera.pose, 4, "pose", what)
    if np.any(np.abs(pose[3] - [0.0, 0.0, 0.0, 1.0]) > EXACT):
        raise InvalidRequest(
            f"{what}: the last row of pose must be [0, 0, 0, 1], got {pose[3].tolist()}", ["pose"]
        )
    rotation = pose[:3, :3]
    error = float(np.linalg.norm(rotation.T @ rotation - np.eye(3)))
    if error > ROTATION_TOLERANCE or np.linalg.det(rotation) < 0:
        raise InvalidRequest(
            f"{what}: the rotation of pose is not a rotation (‖RᵀR − I‖ = {error:.2g}, "
            f"det = {np.linalg.det(rotation):.3f})",
            ["pose"],
        )
    try:
        intrinsics = CameraIntrinsics(
            width=camera.width,
            height=camera.height,
            fx=k[0, 0],
            fy=k[1, 1],
            cx=k[0, 2],
            cy=k[1, 2],
        )
    except ValidationError as failure:
        raise InvalidRequest.from_validation(failure, f"{what} K") from None
    return CameraView(intrinsics=intrinsics, pose=Pose.from_matrix(pose))


def _square(rows: Matrix, size: int, name: str, what: str) -> np.ndarray:
    if len(rows) != size or any(len(row) != size for row in rows):
        shape = f"{len(rows)} rows of {sorted({len(row) for row in rows})} numbers"
        raise InvalidRequest(f"{what}: {name} must be {size}×{size}, got {shape}", [name])
    return np.array(rows, dtype=float)
