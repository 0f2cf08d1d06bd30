"""Segment the objects on the table from one RGB-D frame, with no model of them.

Deproject the depth into the world, crop to the workspace, remove the table plane (RANSAC),
leave out what lies near points of other bodies (the closed hand, when given), cluster what
is left by position and colour (DBSCAN whose links join points of like colour only, so that
touching objects of different colours part), keep the object's clusters: those where the
object is expected, when that is given (the arm that carries a closed hand is in view too,
and nearer the workspace centre than the object under it), else the one nearest the
workspace centre among the sizeable ones (or every sizeable one, `segment_all`, nearest
first, an object that a nearer one cuts in two joined again); downsample to a point count
and estimate normals oriented towards the camera. An external mask replaces plane removal
and clustering, so that any segmenter (SAM2, GroundingDINO, ...) can be plugged in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, Pose, RGBDFrame, WorkspaceBox
from shapegrasp.services.perception.deproject import deproject, project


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
    colour_step: float | None = 0.1
    """neighbouring points whose chromaticities (r, g, b over their sum) differ by more than
    this in any channel belong to different objects (None: geometry alone, for objects whose
    print has many colours)"""
    min_object_points: int = 40
    """a cluster of fewer coarse points than this (6 cm² at 4 mm) is no object on its own,
    when every object is segmented"""
    min_object_height: float = 0.01
    """m: a cluster whose highest point stands less than this over the table plane is no object
    when every object is segmented (depth noise on the table seen from above)"""
    hidden_gap: float | None = 0.08
    """m: two clusters of like colour (`colour_step`) at most this far apart whose gap the
    camera did not see (behind a nearer object, or no depth) are one object that the nearer
    one cuts in two, when every object is segmented (None: never joined)"""
    hidden_margin: float = 0.01
    """m: how much nearer than the gap an object must be seen to hide it"""
    min_piece: int = 40
    """a piece of fewer coarse points than this (a highlight) is part of what it touches"""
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


def clusters(
    points: np.ndarray, colours: np.ndarray, config: SegmentConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(coarse points, their labels, −1 for noise): DBSCAN (`cluster_eps`, 3 points) over the
    points downsampled to `cluster_voxel`, whose neighbours are linked only where their
    chromaticities differ by at most `colour_step` (touching objects of different colours
    part); a piece smaller than `min_piece` points (a highlight, a label) joins the cluster
    it touches most."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.colors = o3d.utility.Vector3dVector(colours)
    cloud = cloud.voxel_down_sample(config.cluster_voxel)
    coarse, colour = np.asarray(cloud.points), np.asarray(cloud.colors)
    pairs = cKDTree(coarse).query_pairs(config.cluster_eps, output_type="ndarray")
    counts = np.bincount(pairs.reshape(-1), minlength=len(coarse)) + 1
    core = counts >= 3
    linked = pairs[core[pairs[:, 0]] & core[pairs[:, 1]]]
    if config.colour_step is not None:
        chroma = colour / np.maximum(colour.sum(axis=1, keepdims=True), 1e-6)
        alike = np.abs(chroma[linked[:, 0]] - chroma[linked[:, 1]]).max(axis=1)
        linked = linked[alike <= config.colour_step]
    labels = _components(len(coarse), linked)
    labels[~core] = -1
    labels = _joined(labels, pairs, core, config.min_piece)
    return coarse, labels


def _components(count: int, pairs: np.ndarray) -> np.ndarray:
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(count, count))
    return connected_components(graph, directed=False)[1]


def _joined(labels: np.ndarray, pairs: np.ndarray, core: np.ndarray, min_piece: int) -> np.ndarray:
    """Pieces under `min_piece` points merged into the piece they share most neighbour pairs
    with, and each border point (not core) given the label of a core neighbour."""
    labels = labels.copy()
    sizes = np.bincount(labels[labels >= 0], minlength=labels.max(initial=-1) + 1)
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    across = (a >= 0) & (b >= 0) & (a != b)
    for small in np.flatnonzero((sizes > 0) & (sizes < min_piece)):
        touching = np.concatenate([b[across & (a == small)], a[across & (b == small)]])
        touching = touching[sizes[touching] >= min_piece]
        if len(touching):
            labels[labels == small] = np.bincount(touching).argmax()
    border = ~core & (labels < 0)
    for i, j in pairs:
        if border[i] and labels[j] >= 0 and core[j]:
            labels[i], border[i] = labels[j], False
        elif border[j] and labels[i] >= 0 and core[i]:
            labels[j], border[j] = labels[i], False
    return labels


def _substantial(labels: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """The labels of clusters at least `min_cluster_share` of the largest's size."""
    if labels.max(initial=-1) < 0:
        raise InvalidRequest("no object left after table removal (no cluster found)", ["depth"])
    sizes = np.bincount(labels[labels >= 0])
    return np.flatnonzero(sizes >= config.min_cluster_share * sizes.max())


def _workspace_centre(config: SegmentConfig) -> np.ndarray:
    """(x, y) of the workspace's centre."""
    workspace = config.workspace
    return (np.array(workspace.minimum[:2]) + np.array(workspace.maximum[:2])) / 2


def _by_distance_from_centre(
    coarse: np.ndarray, labels: np.ndarray, chosen: np.ndarray, config: SegmentConfig
) -> np.ndarray:
    """`chosen` labels ordered by how far their clusters' centres lie from the workspace's
    centre (x, y), nearest first."""
    centre = _workspace_centre(config)
    distances = [np.linalg.norm(coarse[labels == k, :2].mean(axis=0) - centre) for k in chosen]
    return chosen[np.argsort(distances, kind="stable")]


def object_clusters(
    points: np.ndarray,
    colours: np.ndarray,
    config: SegmentConfig,
    expected: np.ndarray | None = None,
) -> np.ndarray:
    """Boolean selection of `points` (with their RGB `colours` in [0, 1]) in the object's
    clusters (`clusters`).

    With `expected` (N×3 world points where the object is expected: its first view at its
    last known pose): the clusters that overlap it with at least `min_cluster_share` of
    the best overlap (a hand closed on the object may cut its view in two). Without it, or
    where nothing overlaps (the object was knocked away): the cluster nearest the workspace
    centre among the clusters of a substantial size.
    """
    coarse, labels = clusters(points, colours, config)
    substantial = _substantial(labels, config)
    chosen = None
    if expected is not None and len(expected):
        near, _ = cKDTree(expected).query(coarse, distance_upper_bound=config.expected_radius)
        overlap = np.bincount(labels[np.isfinite(near) & (labels >= 0)])
        if overlap.max(initial=0) > 0:
            chosen = np.flatnonzero(overlap >= config.min_cluster_share * overlap.max())
    if chosen is None:
        chosen = _by_distance_from_centre(coarse, labels, substantial, config)[:1]
    _, nearest = cKDTree(coarse).query(points)
    return np.isin(labels[nearest], chosen)


def every_object(
    points: np.ndarray, colours: np.ndarray, config: SegmentConfig
) -> list[np.ndarray]:
    """A boolean selection of `points` per object on the table: each cluster (`clusters`) of
    at least `min_object_points`, nearest the workspace's centre first (a share of the largest
    would lose a small object beside a big one)."""
    coarse, labels = clusters(points, colours, config)
    if labels.max(initial=-1) < 0:
        return []
    sizes = np.bincount(labels[labels >= 0])
    objects = np.flatnonzero(sizes >= config.min_object_points)
    ordered = _by_distance_from_centre(coarse, labels, objects, config)
    _, nearest = cKDTree(coarse).query(points)
    return [labels[nearest] == k for k in ordered]


def _above_table(
    frame: RGBDFrame,
    config: SegmentConfig,
    exclude: np.ndarray | None = None,
    exclude_radius: float = 0.01,
    empty_ok: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(world points H×W×3, the pixels that may be objects, the table plane): the frame's
    mask where it has one, else what stands above the table's plane in the workspace and
    not within `exclude_radius` of `exclude`; raises when that is nothing, unless `empty_ok`."""
    valid = valid_depth(frame)
    world = deproject(frame.depth, frame.intrinsics, frame.camera_pose)
    if frame.mask is not None:
        selected = valid & frame.mask.astype(bool)
        if not selected.any():
            raise InvalidRequest("the mask selects no pixel with a valid depth", ["mask"])
        return world, selected, None
    inside = valid & in_workspace(config.workspace, np.nan_to_num(world, nan=np.inf))
    plane = table_plane(world[inside], config)
    height = world @ plane[:3] + plane[3]
    selected = inside & (height > config.above_plane)
    if exclude is not None and len(exclude):
        near, _ = cKDTree(exclude).query(world[selected], distance_upper_bound=exclude_radius)
        selected[selected] = ~np.isfinite(near)
    if not selected.any() and not empty_ok:
        raise InvalidRequest("no object left after table removal", ["depth"])
    return world, selected, plane


def _colours(frame: RGBDFrame, selected: np.ndarray) -> np.ndarray:
    """The selected pixels' RGB in [0, 1]; one grey for a frame without colour (depth
    alone), which then clusters by geometry alone."""
    if frame.color is None:
        return np.full((int(selected.sum()), 3), 0.5)
    return frame.color[selected].astype(float) / 255.0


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
    world, selected, plane = _above_table(frame, config, exclude, exclude_radius)
    if frame.mask is None:
        colours = _colours(frame, selected)
        selected[selected] = object_clusters(world[selected], colours, config, expected)
    return _segmentation(frame, world, selected, plane, config)


def segment_all(frame: RGBDFrame, config: SegmentConfig | None = None) -> list[Segmentation]:
    """Every object's cloud in `frame` (`every_object`), nearest the workspace's centre first
    (none when nothing stands on the table); with a mask, the one object it selects."""
    config = config or SegmentConfig()
    world, selected, plane = _above_table(frame, config, empty_ok=True)
    if frame.mask is not None:
        return [_segmentation(frame, world, selected, plane, config)]
    if not selected.any():
        return []
    colours = _colours(frame, selected)
    masks = []
    for part in every_object(world[selected], colours, config):
        mask = np.zeros_like(selected)
        mask[selected] = part
        masks.append(mask)
    if config.hidden_gap is not None:
        chroma = np.zeros((*selected.shape, 3))
        chroma[selected] = colours / np.maximum(colours.sum(axis=1, keepdims=True), 1e-6)
        masks = _joined_behind_others(frame, world, chroma, masks, config)
    out = []
    for mask in masks:
        tallest = float((world[mask] @ plane[:3] + plane[3]).max())  # plane: the frame has no mask
        if mask.sum() >= config.min_points and tallest >= config.min_object_height:
            out.append(_segmentation(frame, world, mask, plane, config))
    return out


def _joined_behind_others(
    frame: RGBDFrame,
    world: np.ndarray,
    chroma: np.ndarray,
    masks: list[np.ndarray],
    config: SegmentConfig,
) -> list[np.ndarray]:
    """`masks` (one per object) with the pieces of an object that a nearer one cuts in two
    joined (`SegmentConfig.hidden_gap`), nearest the workspace's centre first."""
    pieces = _Pieces(frame, world, chroma, masks, config)
    pairs = [
        (a, b)
        for a in range(len(masks))
        for b in range(a + 1, len(masks))
        if pieces.may_be_one(a, b)
    ]
    if not pairs:
        return masks
    groups = _components(len(masks), np.array(pairs))
    joined = [
        np.any([m for m, g in zip(masks, groups, strict=True) if g == k], axis=0)
        for k in np.unique(groups)
    ]
    centre = _workspace_centre(config)
    return sorted(
        joined, key=lambda mask: float(np.linalg.norm(world[mask][:, :2].mean(axis=0) - centre))
    )


class _Pieces:
    """The objects of one frame (pixel masks), to tell which may be one object cut in two."""

    def __init__(
        self,
        frame: RGBDFrame,
        world: np.ndarray,
        chroma: np.ndarray,
        masks: list[np.ndarray],
        config: SegmentConfig,
    ) -> None:
        self.frame, self.world, self.config = frame, world, config
        self.owner = np.full(world.shape[:2], -1)
        """per pixel, the index of the object it shows (−1: none)"""
        for k, mask in enumerate(masks):
            self.owner[mask] = k
        self.samples = [world[mask][:: max(1, int(mask.sum()) // 1500)] for mask in masks]
        self.chroma = [np.median(chroma[mask], axis=0) for mask in masks]

    def may_be_one(self, a: int, b: int) -> bool:
        """Whether objects `a` and `b` may be one: alike in colour, and the line between their
        nearest points, where it is not on them, unknown at every pixel: behind a third
        object, or where the camera measured nothing (an active-stereo camera's shadow beside
        a nearer edge); never where the table or anything behind the line is seen."""
        config = self.config
        gap, nearest = cKDTree(self.samples[a]).query(self.samples[b])
        if gap.min() > config.hidden_gap:
            return False
        step = config.colour_step
        if step is not None and np.abs(self.chroma[a] - self.chroma[b]).max() > step:
            return False
        j = int(np.argmin(gap))
        start, end = self.samples[a][nearest[j]], self.samples[b][j]
        line = start + np.linspace(0.0, 1.0, 12)[1:-1, None] * (end - start)
        u, v, _, inside = project(line, self.frame.intrinsics, self.frame.camera_pose)
        if not inside.all():
            return False
        eye = np.array(self.frame.camera_pose.position)
        whose = self.owner[v, u]
        seen = np.linalg.norm(self.world[v, u] - eye, axis=1)
        behind = seen < np.linalg.norm(line - eye, axis=1) - config.hidden_margin
        unknown = ((whose >= 0) & (whose != a) & (whose != b) & behind) | np.isnan(seen)
        on_them = (whose == a) | (whose == b)
        return bool(unknown.any() and (unknown | on_them).all())


def _segmentation(
    frame: RGBDFrame,
    world: np.ndarray,
    selected: np.ndarray,
    plane: np.ndarray | None,
    config: SegmentConfig,
) -> Segmentation:
    """The selected pixels' cloud, checked, downsampled to `target_points`, with normals
    towards the camera."""
    eye = np.array(frame.camera_pose.position)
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
