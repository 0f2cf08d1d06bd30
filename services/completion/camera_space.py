"""The space a camera saw empty, as a field: its silhouette cone and the space before its depth.

The camera's cloud is splatted into a depth image (the mean depth per pixel) at a pixel size
matched to the cloud's density, and its silhouette is closed and filled, so that dropouts inside
the object (a real sensor's missing returns) do not count as seen-empty. For any point, the
field is positive where the camera proves it empty, in metres:

- outside the silhouette: the distance to it on the image, at the point's depth;
- inside: how far the point lies in front of the observed depth, less `surface_gap`.

Behind the observed surface, inside the silhouette, the field is negative: the camera says
nothing there, and the prior decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from shapegrasp.schemas import CameraView
from shapegrasp.schemas.geometry import transformed

SPLAT_COVERAGE = 2.0
"""Pixel size in multiples of the cloud's median point spacing on the image: every pixel of
the object holds a point or so."""


@dataclass(frozen=True)
class CameraSpaceConfig:
    surface_gap: float = 0.001
    """Space this close in front of the observed depth stays unknown (depth noise), m."""
    silhouette_margin_px: float = 0.0
    """The silhouette is grown by this many (splat) pixels before it bounds the shape."""


class CameraSpace:
    """The free-space field of one camera view of one object cloud (in the cloud's frame);
    `occluders`, what the camera saw of other objects, stop its free space as the object does
    (behind them it is unknown)."""

    def __init__(
        self,
        points: np.ndarray,
        camera: CameraView,
        config: CameraSpaceConfig = CameraSpaceConfig(),
        occluders: np.ndarray | None = None,
    ) -> None:
        self.config = config
        k = camera.intrinsics
        self.origin = np.array(camera.pose.position)
        """where the camera is, in the cloud's frame"""
        self._world_to_camera = np.linalg.inv(camera.pose.matrix())
        self._k = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy]])
        pixels, depth = self._project(points)
        ahead = depth > 0
        pixels, depth = pixels[ahead], depth[ahead]
        spacing = float(np.median(cKDTree(pixels).query(pixels, k=2)[0][:, 1]))
        self.pixel = max(1.0, SPLAT_COVERAGE * spacing)
        """side of one splat pixel, in camera pixels"""
        self.shape = (int(np.ceil(k.height / self.pixel)), int(np.ceil(k.width / self.pixel)))
        if occluders is not None and len(occluders):
            others, other_depth = self._project(occluders)
            pixels = np.concatenate([pixels, others[other_depth > 0]])
            depth = np.concatenate([depth, other_depth[other_depth > 0]])
        cols, rows = np.floor(pixels / self.pixel).astype(np.int64).T
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        cells = np.ravel_multi_index((rows[inside], cols[inside]), self.shape)
        count = np.bincount(cells, minlength=self.shape[0] * self.shape[1])
        total = np.bincount(cells, depth[inside], minlength=len(count))
        seen = (count > 0).reshape(self.shape)
        mean = (total / np.maximum(count, 1)).reshape(self.shape)
        silhouette = ndimage.binary_fill_holes(ndimage.binary_closing(seen, iterations=2))
        silhouette |= seen
        _, index = ndimage.distance_transform_edt(~seen, return_indices=True)
        self.depth = mean[index[0], index[1]]
        """observed depth per splat pixel (inside the silhouette: of the nearest seen pixel)"""
        # pixel centres lie half a pixel from the silhouette's edge
        outside = ndimage.distance_transform_edt(~silhouette) - 0.5
        inner = ndimage.distance_transform_edt(silhouette) - 0.5
        grown = np.where(silhouette, -inner, outside) - config.silhouette_margin_px
        self.silhouette_distance = grown * self.pixel
        """signed distance to the grown silhouette, camera pixels (positive outside)"""
        self._focal = (k.fx + k.fy) / 2

    def _project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N×2 pixel coordinates (u, v), N depths along the optical axis)."""
        camera = transformed(points, self._world_to_camera)
        depth = camera[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            normalised = camera / depth[:, None]
        return normalised @ self._k.T, depth

    def free(self, points: np.ndarray) -> np.ndarray:
        """The field at N×3 points: > 0 where the camera saw them empty, m; −inf where the
        camera cannot tell (behind it or outside its image)."""
        pixels, depth = self._project(points)
        cells = np.nan_to_num(pixels / self.pixel - 0.5, nan=-1.0, posinf=-1.0, neginf=-1.0)
        visible = (depth > 0) & np.all(
            (cells >= 0) & (cells <= np.subtract(self.shape, 1)[::-1]), axis=1
        )
        field = np.full(len(points), -np.inf)
        at, z = cells[visible][:, ::-1].T, depth[visible]
        beside = ndimage.map_coordinates(self.silhouette_distance, at, order=1) * z / self._focal
        before = ndimage.map_coordinates(self.depth, at, order=1) - self.config.surface_gap - z
        field[visible] = np.maximum(beside, before)
        return field
