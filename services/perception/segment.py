"""Segment the object from one RGB-D frame, with no model of the object.

Deproject the depth into the world, crop to the workspace, remove the table plane (RANSAC),
leave out what lies near points of other bodies (the closed hand, when given), keep the
object's clusters (DBSCAN): those where the object is expected, when that is given (the arm
that carries a closed hand is in view too, and nearer the workspace centre than the object
under it), else the one nearest the workspace centre among the sizeable ones; downsample to a
point count and estimate normals oriented towards the camera. An external mask
replaces plane removal and clustering, so that any segmenter (SAM2, GroundingDINO, ...)
can be plugged in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, Pose, RGBDFrame, WorkspaceBox
from shapegrasp.services.perception.deproject import deproject


def in_workspace(workspace: WorkspaceBox, points: np.ndarray) -> np.ndarray:
    return np.all((points >= workspace.minimum) & (points <= workspace.maximum), axis=-1)


@dataclass(frozen=True)
class SegmentConfig:
    workspace: WorkspaceBox = field(default_factory=WorkspaceBox)
    target_points: int = 3000
    min_points: int = 50
    plane_distance: float = 0.004
    plane_voxel: float = 0.005
    above_plane: float = 0.004
    cluster_voxel: float = 0.004
    cluster_eps: float = 0.012
    min_cluster_share: float = 0.2
    """clusters smaller than this share of the largest (specks, table edges) are not objects"""
    normal_radius: float = 0.012
    normal_neighbours: int = 30
    expected_radius: float = 0.02
    """a cluster's points within this of `expected` overlap it, m"""
    seed: int = 0
    """of the table plane's RANSAC"""


BORDER_PX = 2
"""an object pixel this close to the image's edge may be the edge of the view, not of the
object"""


@dataclass
class Segmentation:
    points: np.ndarray
    normals: np.ndarray
    mask: np.ndarray
    """H×W pixels that belong to the object (before downsampling)."""
    plane: np.ndarray | None
    """Table plane (a, b, c, d) with a·x + b·y + c·z + d = 0 and (a, b, c) pointing up."""
    eye: np.ndarray

    @property
    def reaches_border(self) -> bool:
        """Whether the object's pixels reach the image's edge (within `BORDER_PX`): part of it
        may lie outside the view."""
        edge = BORDER_PX
        strips = (self.mask[:edge], self.mask[-edge:], self.mask[:, :edge], self.mask[:, -edge:])
        return any(bool(strip.any()) for strip in strips)


def valid_depth(frame: RGBDFrame) -> np.ndarray:
    """Pixels with a measurement; raises when there is none."""
    depth = frame.depth
    if depth.size == 0:
        raise InvalidRequest("depth is empty", ["depth"])
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        raise InvalidRequest("depth holds no valid measurement (all NaN or ≤ 0)", ["depth"])
    return valid


def table_plane(points: np.ndarray, config: SegmentConfig) -> np.ndarray:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud = cloud.voxel_down_sample(config.plane_voxel)
    if len(cloud.points) < 3:
        raise InvalidRequest("too few points in the workspace to find the table", ["depth"])
    o3d.utility.random.seed(config.seed)  # the same frame gives the same plane
    plane, _ = cloud.segment_plane(config.plane_distance, ransac_n=3, num_iterations=200)
    plane = np.asarray(plane)
    return plane if plane[2] >= 0 else -plane


def camera_pose_on_table(
    depth: np.ndarray, intrinsics: CameraIntrinsics, config: SegmentConfig | None = None
) -> Pose:
    """Where a camera of unknown pose stands over the table it sees: its optical frame in a
    table frame with z up the table's normal, the origin where the optical axis meets the
    table, and x along the image's x. The table is the largest plane in view."""
    config = config or SegmentConfig()
    seen = deproject(depth, intrinsics, Pose()).reshape(-1, 3)
    points = seen[np.isfinite(seen).all(axis=1)]
    a, b, c, d = table_plane(points, config)
    if d < 0:  # the normal towards the camera, at the optical frame's origin
        a, b, c, d = -a, -b, -c, -d
    if c > -0.1:
        raise InvalidRequest(
            "the largest plane in view does not face the camera (it is seen edge-on or "
            "from below): give the camera's pose",
            ["depth"],
        )
    up = np.array([a, b, c])
    origin = np.array([0.0, 0.0, -d / c])
    x = np.array([1.0, 0.0, 0.0]) - up * a
    x /= np.linalg.norm(x)
    axes = np.column_stack([x, np.cross(up, x), up])  # the table's axes, in the optical frame
    pose = np.eye(4)
    pose[:3, :3] = axes.T
    pose[:3, 3] = -axes.T @ origin
    return Pose.from_matrix(pose)


def object_clusters(
    points: np.ndarray, config: SegmentConfig, expected: np.ndarray | None = None
) -> np.ndarray:
    """Boolean selection of `points` in the object's DBSCAN clusters.

    With `expected` (N×3 world points where the object is expected: its first view at its
    last known pose): the clusters that overlap it with at least `min_cluster_share` of
    the best overlap (a hand closed on the object may cut its view in two). Without it, or
    where nothing overlaps (the object was knocked away): the cluster nearest the workspace
    centre among the clusters of a substantial size.
    """
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    coarse = np.asarray(cloud.voxel_down_sample(config.cluster_voxel).points)
    labels = np.asarray(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(coarse)).cluster_dbscan(
            config.cluster_eps, min_points=3
        )
    )
    if labels.max(initial=-1) < 0:
        raise InvalidRequest("no object left after table removal (no cluster found)", ["depth"])
    chosen = None
    if expected is not None and len(expected):
        near, _ = cKDTree(expected).query(coarse, distance_upper_bound=config.expected_radius)
        overlap = np.bincount(labels[np.isfinite(near) & (labels >= 0)])
        if overlap.max(initial=0) > 0:
            chosen = np.flatnonzero(overlap >= config.min_cluster_share * overlap.max())
    if chosen is None:
        workspace = config.workspace
        centre = (np.array(workspace.minimum[:2]) + np.array(workspace.maximum[:2])) / 2
        sizes = np.bincount(labels[labels >= 0])
        substantial = np.flatnonzero(sizes >= config.min_cluster_share * sizes.max())
        distances = [
            np.linalg.norm(coarse[labels == k, :2].mean(axis=0) - centre) for k in substantial
        ]
        chosen = substantial[[np.argmin(distances)]]
    _, nearest = cKDTree(coarse).query(points)
    return np.isin(labels[nearest], chosen)


def segment(
    frame: RGBDFrame,
    config: SegmentConfig | None = None,
    exclude: np.ndarray | None = None,
    exclude_radius: float = 0.01,
    expected: np.ndarray | None = None,
) -> Segmentation:
    """The object's cloud in `frame`, tuned by `config`. What lies within `exclude_radius` of
    `exclude` (N×3 world points of another body in view, the closed hand) is left out;
    `expected` says where the object should be (`object_clusters`)."""
    config = config or SegmentConfig()
    valid = valid_depth(frame)
    world = deproject(frame.depth, frame.intrinsics, frame.camera_pose)
    eye = np.array(frame.camera_pose.position)
    plane = None
    if frame.mask is not None:
        selected = valid & frame.mask.astype(bool)
        if not selected.any():
            raise InvalidRequest("the mask selects no pixel with a valid depth", ["mask"])
    else:
        inside = valid & in_workspace(config.workspace, np.nan_to_num(world, nan=np.inf))
        plane = table_plane(world[inside], config)
        height = world @ plane[:3] + plane[3]
        selected = inside & (height > config.above_plane)
        if exclude is not None and len(exclude):
            near, _ = cKDTree(exclude).query(world[selected], distance_upper_bound=exclude_radius)
            selected[selected] = ~np.isfinite(near)
        if not selected.any():
            raise InvalidRequest("no object left after table removal", ["depth"])
        selected[selected] = object_clusters(world[selected], config, expected)
    points = world[selected]
    if len(points) < config.min_points:
        raise InvalidRequest(
            f"degenerate cloud: {len(points)} object points, fewer than the minimum of "
            f"{config.min_points}",
            ["depth"],
        )
    check_not_degenerate(points)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if len(points) > config.target_points:
        cloud = cloud.farthest_point_down_sample(config.target_points)
    cloud.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(config.normal_radius, config.normal_neighbours)
    )
    cloud.orient_normals_towards_camera_location(eye)
    return Segmentation(
        points=np.asarray(cloud.points),
        normals=np.asarray(cloud.normals),
        mask=selected,
        plane=plane,
        eye=eye,
    )


def check_not_degenerate(points: np.ndarray, min_extent: float = 1e-3) -> None:
    """Refuse clouds that span less than `min_extent` in a second direction (collinear)."""
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) / np.sqrt(len(points))
    if spread[1] < min_extent:
        raise InvalidRequest(
            f"degenerate cloud: the points are collinear (second extent {spread[1] * 1e3:.2f} mm)",
            ["depth"],
        )
