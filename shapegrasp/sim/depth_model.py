"""An active-stereo depth sensor (RealSense D435-like) applied to a perfect depth image.

What such a sensor gets wrong: no return where a surface is seen at grazing incidence,
dropouts at depth edges and at random, and range noise along the viewing ray growing with the
square of the depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shapegrasp.schemas import CameraIntrinsics


@dataclass(frozen=True)
class ActiveStereo:
    """Parameters of an active-stereo depth sensor."""

    max_incidence: float = math.radians(75.0)
    """rad: no return where the viewing ray and the surface normal make a larger angle"""
    edge_jump: float = 0.03
    """a neighbour's depth differing by more than this fraction of the pixel's is an edge"""
    edge_dropout: float = 0.5
    """probability of no return for a pixel next to a depth edge or a pixel without depth"""
    dropout: float = 0.05
    """probability of no return for any pixel"""
    noise_std: float = 0.0017
    """m: standard deviation of the range noise at `noise_depth`"""
    noise_depth: float = 0.6
    """m: the depth at which the noise is `noise_std`; it grows with the depth squared"""


D435 = ActiveStereo()
"""A RealSense D435 at its default settings, roughly."""


def active_stereo_depth(
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    rng: np.random.Generator,
    sensor: ActiveStereo = D435,
) -> np.ndarray:
    """What `sensor` measures of the perfect H×W `depth` (m along the optical axis, NaN: none).

    Returns H×W depth in metres along the optical axis, NaN where there is no return.
    """
    u, v = np.meshgrid(np.arange(intrinsics.width), np.arange(intrinsics.height))
    rays = np.dstack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)]
    )
    edge = _edges(depth, sensor.edge_jump)
    grazing = ~edge & _grazing(rays * depth[..., None], rays, sensor.max_incidence)
    at_edge = edge & (rng.random(depth.shape) < sensor.edge_dropout)
    dropped = rng.random(depth.shape) < sensor.dropout
    ray_length = np.linalg.norm(rays, axis=-1)
    std = sensor.noise_std * (depth / sensor.noise_depth) ** 2
    along_ray = rng.standard_normal(depth.shape) * std / (depth * ray_length)
    return np.where(grazing | at_edge | dropped, np.nan, depth * (1.0 + along_ray))


def _edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels with a depth whose 4-neighbours include one without depth or a relative jump."""
    padded = np.pad(depth, 1, mode="edge")
    centre = padded[1:-1, 1:-1]
    edge = np.zeros(depth.shape, dtype=bool)
    for neighbour in (padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]):
        edge |= ~(np.abs(neighbour - centre) <= jump * centre)  # NaN neighbours are edges
    return edge & np.isfinite(depth)


def _grazing(points: np.ndarray, rays: np.ndarray, max_incidence: float) -> np.ndarray:
    """Pixels whose surface normal (from central differences) is beyond `max_incidence` from
    the viewing ray; False where a neighbour has no point or at the image border."""
    normals = np.full(points.shape, np.nan)
    normals[1:-1, 1:-1] = np.cross(
        points[1:-1, 2:] - points[1:-1, :-2], points[2:, 1:-1] - points[:-2, 1:-1]
    )
    along = np.einsum("ijk,ijk->ij", normals, rays) ** 2
    limit = math.cos(max_incidence) ** 2 * np.sum(normals**2, -1) * np.sum(rays**2, -1)
    return along < limit
