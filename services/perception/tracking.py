"""Where the object is now relative to its canonical cloud: ICP, with a global fallback.

`track` returns T with p_now = T · p_canonical. It tries ICP from the centroid-aligned
start (point-to-point within 2 cm, then point-to-plane within 5 mm); when that fits poorly
(the object fell or rolled) it initialises from FPFH features matched by RANSAC and refines
with ICP again. From a given start (a pose known a moment ago) it runs ICP alone, unless the
frame contradicts what it finds (a closing hand pushed the object beyond ICP's reach): then it
also starts from that pose moved onto the view and turned about the vertical.
`track_shape` does the same against a completed shape instead of the first view. A pose
whose fitness or RMSE is poor, or that the overlap leaves weakly constrained in a way that
matters (a thin edge seen after the object tipped; not a round fruit's free turn), is
returned flagged (`ok = False`) with the reason, never as good. `seen_through` checks a pose
against the frame itself, hidden parts and all: the share of the object's points, so placed,
behind which the camera sees farther (where the object cannot be).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import RGBDFrame
from shapegrasp.schemas.geometry import transformed
from shapegrasp.services.perception.deproject import project

reg = o3d.pipelines.registration

SEE_THROUGH_MARGIN = 0.01
"""how much farther than a placed point the camera must measure to see through it, m"""
SEE_THROUGH_TOLERANCE = 0.002
"""how far across the view a placed point may be off before the camera can see through it, m"""


@dataclass(frozen=True)
class TrackConfig:
    voxel: float = 0.004
    coarse_distance: float = 0.02
    fine_distance: float = 0.005
    min_fitness: float = 0.6
    max_rmse: float = 0.0025
    min_constraint: float = 0.004
    lever_arm: float = 0.05
    ransac_iterations: int = 100_000
    seed: int = 0


PUSH_TURNS_DEG = (0.0, 20.0, -20.0, 45.0, -45.0)
"""turns about the vertical that `track` starts from when a start alone is contradicted"""

SHAPE_FIT = TrackConfig(min_fitness=0.9)
"""`track_shape`'s default: a whole shape must explain nearly all of the view (a view may see
only part of another view, but all of it lies on the shape)"""


@dataclass
class Track:
    transform: np.ndarray
    fitness: float
    rmse: float
    method: str
    ok: bool
    reason: str


def _cloud(points: np.ndarray, voxel: float) -> o3d.geometry.PointCloud:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(voxel)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(3 * voxel, 30))
    return cloud


def _refine(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    start: np.ndarray,
    config: TrackConfig,
) -> reg.RegistrationResult:
    point = reg.TransformationEstimationPointToPoint()
    coarse = reg.registration_icp(source, target, config.coarse_distance, start, point)
    plane = reg.TransformationEstimationPointToPlane()
    return reg.registration_icp(source, target, config.fine_distance, coarse.transformation, plane)


def _global_start(
    source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud, config: TrackConfig
) -> np.ndarray:
    feature = o3d.geometry.KDTreeSearchParamHybrid(5 * config.voxel, 100)
    source_features = reg.compute_fpfh_feature(source, feature)
    target_features = reg.compute_fpfh_feature(target, feature)
    o3d.utility.random.seed(config.seed)
    result = reg.registration_ransac_based_on_feature_matching(
        source,
        target,
        source_features,
        target_features,
        True,
        3 * config.voxel,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(3 * config.voxel),
        ],
        reg.RANSACConvergenceCriteria(config.ransac_iterations, 0.999),
    )
    return result.transformation


def track(
    canonical: np.ndarray,
    current: np.ndarray,
    config: TrackConfig | None = None,
    start: np.ndarray | None = None,
    frame: RGBDFrame | None = None,
    max_seen_through: float = 0.04,
) -> Track:
    """The rigid transform from the canonical cloud to the current one, judged.

    ICP starts from the centroids aligned, with the global search when that fits poorly; or,
    given `start` (4×4, a pose known a moment ago), from there: a partial view (the object
    half hidden) fits poorly even where it is, and a global match would flip it. When that
    pose fits poorly or `frame` sees through more than `max_seen_through` of the object so
    placed (pixel by pixel: `seen_through` with no tolerance, which a pose a few pixels off
    already trips), ICP also starts from `start` moved so that the centroids align and from
    both turned about the vertical (`PUSH_TURNS_DEG`); of the fits, the one that `frame` sees
    through least counts, if it fits and `frame` sees through less of it than of the first.
    """
    config = config or TrackConfig()
    source, target = _cloud(canonical, config.voxel), _cloud(current, config.voxel)
    if start is None:
        return _register(source, target, _centroids_aligned(source, target), config, True)
    found = _register(source, target, start, config, False)
    if frame is None:
        return found

    def preference(fit: Track) -> tuple[bool, float, float]:
        through = seen_through(transformed(canonical, fit.transform), frame, tolerance=0.0)
        return (_fits(fit.fitness, fit.rmse, config), -through, fit.fitness)

    first = preference(found)
    fits_well, through = first[0], -first[1]
    if fits_well and through <= max_seen_through:
        return found
    starts = _pushed_starts(source, target, start)
    fits = [_register(source, target, s, config, False) for s in starts]
    for fit in fits:
        fit.method = "icp from a pushed start"
    best = max(fits, key=preference)
    chosen = preference(best)
    return best if chosen[0] and chosen > first else found


def _pushed_starts(
    source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud, start: np.ndarray
) -> list[np.ndarray]:
    """`start`, and `start` moved so that the canonical centroid (`source`'s, so placed) meets
    the view's (`target`'s), each turned about the vertical through that centroid by
    `PUSH_TURNS_DEG`; `start` itself left out, as tried already."""
    placed = transformed(np.asarray(source.points).mean(axis=0, keepdims=True), start)[0]
    shift = np.asarray(target.points).mean(axis=0) - placed
    starts = []
    for offset in (np.zeros(3), shift):
        moved = start.copy()
        moved[:3, 3] += offset
        for degrees in PUSH_TURNS_DEG:
            turn = Rotation.from_euler("z", degrees, degrees=True).as_matrix()
            starts.append(_turned_about(placed + offset, turn) @ moved)
    return starts[1:]


def track_shape(
    shape: np.ndarray,
    current: np.ndarray,
    frame: RGBDFrame | None = None,
    config: TrackConfig | None = None,
    start: np.ndarray | None = None,
) -> Track:
    """The rigid transform from a completed shape (its surface samples, canonical) to the
    object seen now. The view is registered onto the shape and the result inverted, so
    fitness is the share of the view that the shape explains: a shape's far side, which no
    view sees, does not count against it. Without `start`, ICP runs from the 24 turns of the
    cube's rotation group about the view's centre and from a global feature match: a lost
    object may lie any way up. Of the fits that explain the view (`SHAPE_FIT`: nearly all of
    it), the one that `frame` sees through least
    counts (a mug turned half round explains a view of its body as well, but puts its handle
    where the camera sees past it); without a frame, the best fit."""
    config = config or SHAPE_FIT
    source, target = _cloud(current, config.voxel), _cloud(shape, config.voxel)
    if start is not None:
        found = _register(source, target, np.linalg.inv(start), config, False)
        found.transform = np.linalg.inv(found.transform)
        return found
    aligned = _centroids_aligned(source, target)
    centre = np.asarray(source.points).mean(axis=0)
    starts = [aligned @ _turned_about(centre, turn) for turn in CUBE_TURNS]
    fits = [(_refine(source, target, s, config), "icp from a turn") for s in starts]
    global_start = _global_start(source, target, config)
    fits.append((_refine(source, target, global_start, config), "fpfh_ransac+icp"))

    def preference(fit: tuple[reg.RegistrationResult, str]) -> tuple:
        result = fit[0]
        if frame is None or not _good(result, config):
            return (_good(result, config), 0.0, result.fitness)
        placed = transformed(shape, np.linalg.inv(result.transformation))
        return (True, -seen_through(placed, frame, tolerance=0.0), result.fitness)

    result, method = max(fits, key=preference)
    found = _judged(source, target, result, method, config)
    found.transform = np.linalg.inv(found.transform)
    return found


CUBE_TURNS = Rotation.create_group("O").as_matrix()
"""the 24 rotations of the cube: starts a lost object is tracked from, any way up"""


def _turned_about(centre: np.ndarray, turn: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = turn
    out[:3, 3] = centre - turn @ centre
    return out


def _centroids_aligned(
    source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud
) -> np.ndarray:
    start = np.eye(4)
    start[:3, 3] = np.asarray(target.points).mean(axis=0) - np.asarray(source.points).mean(axis=0)
    return start


def _register(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    start: np.ndarray,
    config: TrackConfig,
    search_globally: bool,
) -> Track:
    """ICP from `start` (and, when that fits poorly and `search_globally`, from a global
    feature match), judged by fit and by how firmly the overlap pins the pose."""
    result, method = _refine(source, target, start, config), "icp"
    if search_globally and not _good(result, config):
        fallback = _refine(source, target, _global_start(source, target, config), config)
        if fallback.fitness > result.fitness:
            result, method = fallback, "fpfh_ransac+icp"
    return _judged(source, target, result, method, config)


def _judged(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    result: reg.RegistrationResult,
    method: str,
    config: TrackConfig,
) -> Track:
    transform = np.asarray(result.transformation)
    reason = ""
    if not _good(result, config):
        reason = (
            f"poor fit: fitness {result.fitness:.2f} (need ≥ {config.min_fitness}), "
            f"RMSE {result.inlier_rmse * 1e3:.1f} mm (need ≤ {config.max_rmse * 1e3:.1f} mm)"
        )
    elif (weakest := constraint(source, target, transform, config)) < config.min_constraint:
        reason = (
            f"poorly constrained: the overlap pins the pose down to {weakest:.4f} "
            f"(need ≥ {config.min_constraint})"
        )
    return Track(transform, result.fitness, result.inlier_rmse, method, not reason, reason)


def constraint(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    transform: np.ndarray,
    config: TrackConfig,
) -> float:
    """How firmly the matched points pin down every motion that would move the object's seen
    surface: 1 means pinned in every such direction; near 0, one in which the match can slide
    or turn freely although the object would not look the same.

    Both are point-to-plane information matrices, rotations scaled by `lever_arm`: one of the
    overlap (how the current view constrains the pose), one of the whole canonical cloud (how
    far a motion moves it off itself). A motion that leaves the canonical surface where it was,
    such as a turn about an upright can's axis or about a round fruit's centre, is a symmetry
    of what was seen and so of the shape completed from it: planning on the shape does not
    depend on it, and it is left out.
    """
    placed = transformed(np.asarray(source.points), transform)
    distance, nearest = cKDTree(np.asarray(target.points)).query(
        placed, distance_upper_bound=config.fine_distance
    )
    matched = np.isfinite(distance)
    if matched.sum() < 6:
        return 0.0
    centre = placed[matched].mean(axis=0)
    target_normals = np.asarray(target.normals)[nearest[matched]]
    overlap = _information(placed[matched], target_normals, centre, config.lever_arm)
    normals = np.asarray(source.normals) @ transform[:3, :3].T
    own_values, own_motions = np.linalg.eigh(
        _information(placed, normals, centre, config.lever_arm)
    )
    moving = own_motions[:, own_values >= config.min_constraint]
    return float(np.linalg.eigvalsh(moving.T @ overlap @ moving).min())


def _information(
    points: np.ndarray, normals: np.ndarray, centre: np.ndarray, lever_arm: float
) -> np.ndarray:
    """J^T J / N of point-to-plane residuals over the motion (rotation × lever_arm about
    `centre`, translation): how much each small rigid motion moves the points off their planes."""
    jacobian = np.hstack([np.cross(points - centre, normals) / lever_arm, normals])
    return jacobian.T @ jacobian / len(jacobian)


def _good(result: reg.RegistrationResult, config: TrackConfig) -> bool:
    return _fits(result.fitness, result.inlier_rmse, config)


def _fits(fitness: float, rmse: float, config: TrackConfig) -> bool:
    """Whether a fit's fitness and inlier RMSE pass `config`'s judge."""
    return fitness >= config.min_fitness and rmse <= config.max_rmse


def seen_through(
    points: np.ndarray,
    frame: RGBDFrame,
    margin: float = SEE_THROUGH_MARGIN,
    tolerance: float = SEE_THROUGH_TOLERANCE,
) -> float:
    """The share of `points` (world, N×3) behind which `frame` measures a depth more than
    `margin` farther, among those it measures at all: ~0 for the object at its true pose, even
    half hidden (what hides it is nearer), large for a wrong one.

    A point counts as seen through only if every pixel within `tolerance` of it (at the points'
    median depth) measures farther: a pose off by less than that, or a silhouette a pixel
    wide, moves points along the object's edge onto the table behind it, which says nothing
    about the pose.
    """
    k = frame.intrinsics
    u, v, depth, inside = project(points, k, frame.camera_pose)
    ahead = depth > 1e-6
    if not ahead.any():
        return 0.0
    returned = np.isfinite(frame.depth) & (frame.depth > 0)  # no return (a dropout) says nothing
    nearest = np.where(returned, frame.depth, np.inf)
    radius = int(np.ceil(k.fx * tolerance / np.median(depth[ahead])))
    if radius > 0:
        nearest = minimum_filter(nearest, size=2 * radius + 1, mode="nearest")
    measured = np.full(len(points), np.inf)
    measured[inside] = nearest[v[inside], u[inside]]
    known = np.isfinite(measured)
    if not known.any():
        return 0.0
    return float(np.mean(measured[known] > depth[known] + margin))
