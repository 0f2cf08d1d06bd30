"""One completion request: check the evidence, run the chosen method, package the result."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    CompletionRequest,
    CompletionResult,
    PointCloud,
    TactileReading,
    Timing,
    TriangleMesh,
)
from shapegrasp.services.completion.baselines import convex_hull, mirror
from shapegrasp.services.completion.camera_space import CameraSpace, CameraSpaceConfig
from shapegrasp.services.completion.infer import Completer
from shapegrasp.services.completion.smoothing import onto_local_planes
from shapegrasp.services.completion.viewpoint import implied_viewpoint, viewpoint_camera

MIN_POINTS = 50
MAX_EXTENT = 0.6
"""No object on the table is larger than this, m: a wider cloud is not one object."""
RESULT_POINTS = 3000
CONTACT_TOLERANCE = 0.001
"""A touched point bounds the shape from this far inside where its element felt the surface,
m: the placement's error (the tracked pose, the pad's compliance) must not grow the shape."""


def _normals(points: np.ndarray) -> np.ndarray:
    """Normals estimated from neighbours, oriented away from the cloud's centroid."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.015, max_nn=30))
    normals = np.asarray(cloud.normals)
    outward = np.einsum("ij,ij->i", points - points.mean(axis=0), normals) < 0
    normals[outward] *= -1
    return normals


def evidence(
    request: CompletionRequest,
    smooth: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(surface points, their normals, free-space points) of a request, checked: the cloud's
    first, then the other views', then the tactile patches'; with `smooth`, each view's points
    are moved onto their local surface (the depth noise)."""
    if len(request.cloud.points) < MIN_POINTS:
        raise InvalidRequest(
            f"the cloud has {len(request.cloud.points)} points; completion needs {MIN_POINTS}"
        )
    views = [request.cloud, *request.views]
    seen = [view.points.astype(np.float64) for view in views]
    extent = float(np.ptp(np.concatenate(seen), axis=0).max())
    if extent > MAX_EXTENT:
        raise InvalidRequest(
            f"the cloud spans {extent:.2f} m; one object on the table spans at most {MAX_EXTENT} m"
        )
    normals = np.concatenate(
        [
            view.normals.astype(np.float64) if view.normals is not None else _normals(raw)
            for view, raw in zip(views, seen, strict=True)
        ]
    )
    points = np.concatenate([onto_local_planes(p) if smooth else p for p in seen])
    if request.tactile is not None:
        for patch in request.tactile.patches:
            points = np.concatenate([points, patch.patch.points])
            normals = np.concatenate(
                [
                    normals,
                    patch.patch.normals
                    if patch.patch.normals is not None
                    else _normals(patch.patch.points),
                ]
            )
    free = [space.cloud.points.astype(np.float64) for space in request.free_space]
    if request.neighbours is not None:  # another object's surface is not this one's
        free.append(request.neighbours.points.astype(np.float64))
    return points, normals, np.concatenate(free) if free else np.zeros((0, 3))


def touched_support(
    tactile: TactileReading | None, camera: CameraSpace | None
) -> tuple[np.ndarray, int]:
    """(the points touch bounds the shape with, how many the camera contradicts): each active
    element's contact point, `CONTACT_TOLERANCE` inside the surface it felt, unless the camera
    saw that point empty (a contact placed wrong). Touch bounds the shape as sight does: the
    object reaches at least as far as where the hand felt it, on the side no camera saw."""
    if tactile is None or not tactile.patches:
        return np.zeros((0, 3)), 0
    centres = np.array([p.patch.points.mean(axis=0) for p in tactile.patches])
    normals = np.array(
        [
            p.patch.normals.mean(axis=0) if p.patch.normals is not None else np.zeros(3)
            for p in tactile.patches
        ]
    )
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    outward = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    inside = centres - CONTACT_TOLERANCE * outward
    if camera is None:
        return inside, 0
    seen_empty = camera.free(inside) > 0
    return inside[~seen_empty], int(seen_empty.sum())


@dataclass(frozen=True)
class OtherView:
    """A view besides the request's cloud (`CompletionRequest.views`): its points (smoothed as
    the fit sees them), and the free space of its camera."""

    points: np.ndarray
    camera: CameraSpace


def other_views(
    request: CompletionRequest,
    points: np.ndarray,
    occluders: np.ndarray | None,
    config: CameraSpaceConfig | None,
) -> list[OtherView]:
    """Each of the request's other views with its camera (`view_cameras`), or else with one
    at the viewpoint its normals face (a camera's do: `viewpoint.implied_viewpoint`), as an
    `OtherView`; `points`: the evidence after the cloud's, the views' first. A view with
    neither a camera nor normals that face one viewpoint adds its points to the fit only."""
    out, start = [], 0
    cameras = [*request.view_cameras, *[None] * (len(request.views) - len(request.view_cameras))]
    for view, camera in zip(request.views, cameras, strict=True):
        seen = points[start : start + len(view.points)]
        start += len(view.points)
        if camera is None and view.normals is not None:
            with contextlib.suppress(InvalidRequest):  # the normals face no one viewpoint
                camera = viewpoint_camera(seen, implied_viewpoint(seen, view.normals))
        if camera is None:
            continue
        out.append(
            OtherView(seen, CameraSpace(seen, camera, config or CameraSpaceConfig(), occluders))
        )
    return out


def complete(
    request: CompletionRequest,
    completer: Completer | None,
    camera_space: CameraSpaceConfig | None = None,
) -> CompletionResult:
    """The completed watertight mesh and a cloud sampled from it, in the request's frame; a
    camera's free space drawn as `camera_space` says."""
    started = time.perf_counter()
    points, normals, free = evidence(request, smooth=request.method == "igr")
    latent, offset, warnings, stages = None, None, [], {}
    if request.method == "convex_hull":
        mesh = convex_hull(points)
    elif request.method == "mirror":
        mesh = mirror(points, free)
    else:
        if completer is None:
            raise InvalidRequest("this completion service has no trained prior loaded")
        seen = points[: len(request.cloud.points)]  # what `camera` saw
        view = request.camera
        if view is None and request.viewpoint is not None:
            view = viewpoint_camera(seen, np.array(request.viewpoint))
        occluders = None if request.neighbours is None else request.neighbours.points
        camera = (
            None
            if view is None
            else CameraSpace(seen, view, camera_space or CameraSpaceConfig(), occluders)
        )
        others = other_views(request, points[len(seen) :], occluders, camera_space)
        touched, contradicted = touched_support(request.tactile, camera)
        result = completer.complete(
            points,
            normals,
            free,
            camera,
            request.latent_init,
            request.offset_init,
            request.seed,
            seen,
            touched,
            np.concatenate([other.points for other in others]) if others else None,
            tuple(other.camera for other in others),
        )
        mesh, warnings = result.mesh, result.warnings
        if contradicted:
            warnings.append(
                f"{contradicted} of {len(request.tactile.patches)} tactile contacts lie where "
                "the camera saw empty space: they pull the surface but do not bound it"
            )
        latent, offset = result.latent.astype(np.float32), tuple(float(v) for v in result.offset)
        stages = {k: v for k, v in result.timing.items() if k != "total_s"}
    cloud, faces = trimesh.sample.sample_surface(mesh, RESULT_POINTS, seed=request.seed)
    return CompletionResult(
        mesh=TriangleMesh(frame=request.cloud.frame, vertices=mesh.vertices, faces=mesh.faces),
        cloud=PointCloud(frame=request.cloud.frame, points=cloud, normals=mesh.face_normals[faces]),
        latent=latent,
        offset=offset,
        method=request.method,
        watertight=bool(mesh.is_watertight),
        warnings=warnings,
        timing=Timing(total_s=time.perf_counter() - started, **stages),
    )
