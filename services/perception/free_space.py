"""Space the camera proves empty: along each ray, everything before the observed depth.

Around the segmented object (its bounding box grown by `margin`), every sampled pixel ray is
free from where it enters that region up to `surface_gap` before what the camera saw there.
Rays through the object's silhouette carve in front of its surface; rays beside it (they see
the table or nothing) carve the whole region — the silhouette, which is what bounds a
completion's width and height. Points just below the table under the object are free too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapegrasp.schemas import RGBDFrame
from shapegrasp.services.perception.deproject import pixel_rays


@dataclass(frozen=True)
class FreeSpaceConfig:
    margin: float = 0.05
    surface_gap: float = 0.006
    pixel_stride: int = 4
    samples_per_ray: int = 6
    below_table: float = 0.02
    max_points: int = 6000
    seed: int = 0


def camera_free_space(
    frame: RGBDFrame, object_points: np.ndarray, config: FreeSpaceConfig | None = None
) -> np.ndarray:
    """N×3 world points outside the object, seen so by the camera."""
    config = config or FreeSpaceConfig()
    rng = np.random.default_rng(config.seed)
    low = object_points.min(axis=0) - config.margin
    high = object_points.max(axis=0) + config.margin
    low[2] = max(low[2], config.surface_gap)

    stride = config.pixel_stride
    rays = pixel_rays(frame.intrinsics)[::stride, ::stride].reshape(-1, 3)
    depth = frame.depth[::stride, ::stride].reshape(-1).astype(float)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    transform = frame.camera_pose.matrix()
    directions = rays @ transform[:3, :3].T  # world, scaled so that the optical z is 1
    origin = transform[:3, 3]

    # Slab intersection of every ray with the region [low, high]: parameters in depth units.
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (low - origin) / directions
        t2 = (high - origin) / directions
    enter = np.nanmax(np.minimum(t1, t2), axis=1).clip(min=0.0)
    leave = np.nanmin(np.maximum(t1, t2), axis=1)
    stop = np.minimum(leave, depth - config.surface_gap)
    hit = stop > enter
    fractions = rng.random((int(hit.sum()), config.samples_per_ray))
    t = enter[hit, None] + fractions * (stop - enter)[hit, None]
    along_rays = origin + t[..., None] * directions[hit, None, :]

    footprint = rng.uniform(low[:2], high[:2], size=(config.max_points // 4, 2))
    under = np.column_stack(
        [footprint, rng.uniform(-config.below_table, -config.surface_gap, len(footprint))]
    )
    points = np.vstack([along_rays.reshape(-1, 3), under])
    if len(points) > config.max_points:
        points = points[rng.choice(len(points), config.max_points, replace=False)]
    return points
