"""Wiring of the perception service.

It answers `keys.PERCEPTION_SEGMENT`, `PERCEPTION_TRACK` and `PERCEPTION_TRANSFORM`.
"""

from __future__ import annotations

import time

import numpy as np

from shapegrasp.platform import keys
from shapegrasp.platform.runtime import Handler, Service
from shapegrasp.schemas import (
    PointCloud,
    Pose,
    SegmentRequest,
    SegmentResult,
    Timing,
    TrackRequest,
    TrackResult,
    TransformRequest,
    TransformResult,
)
from shapegrasp.schemas.geometry import transformed
from shapegrasp.services.perception.segment import SegmentConfig, segment
from shapegrasp.services.perception.tracking import HELD, seen_through, track, track_shape
from shapegrasp.services.perception.transforms import transform_cloud


class PerceptionService(Service):
    name = "perception"

    def operations(self) -> dict[keys.Operation, Handler]:
        return {
            keys.PERCEPTION_SEGMENT: self.segment,
            keys.PERCEPTION_TRACK: self.track,
            keys.PERCEPTION_TRANSFORM: self.transform,
        }

    def segment(self, request: SegmentRequest) -> SegmentResult:
        start = time.perf_counter()
        found = segment(request.frame, SegmentConfig(request.workspace, request.target_points))
        done = time.perf_counter()
        return SegmentResult(
            cloud=PointCloud(points=found.points, normals=found.normals),
            table_plane=None if found.plane is None else tuple(found.plane),
            object_pixels=int(found.mask.sum()),
            reaches_image_border=found.reaches_border,
            timing=Timing(total_s=done - start, segment_s=done - start),
        )

    def track(self, request: TrackRequest) -> TrackResult:
        start = time.perf_counter()
        exclude = None if request.exclude is None else request.exclude.points
        initial = None if request.initial is None else request.initial.matrix()
        expected = None if initial is None else transformed(request.canonical.points, initial)
        config = SegmentConfig(
            request.workspace,
            exclude=exclude,
            exclude_radius=request.exclude_radius_m,
            expected=expected,
        )
        found = segment(request.frame, config)
        segmented = time.perf_counter()
        if request.shape:
            result = track_shape(
                request.canonical.points, found.points, request.frame, start=initial
            )
        else:
            result = track(
                request.canonical.points,
                found.points,
                HELD if exclude is not None else None,
                start=initial,
                frame=request.frame,
                max_seen_through=request.max_seen_through,
            )
        placed = transformed(request.canonical.points, result.transform)
        through = seen_through(placed, request.frame)
        done = time.perf_counter()
        return TrackResult(
            pose=Pose.from_matrix(result.transform).rounded(),
            fitness=result.fitness,
            rmse_m=result.rmse,
            seen_through=through,
            method=result.method,
            ok=result.ok,
            reason=result.reason,
            cloud=PointCloud(points=found.points, normals=found.normals),
            timing=Timing(
                total_s=done - start, segment_s=segmented - start, register_s=done - segmented
            ),
        )

    def transform(self, request: TransformRequest) -> TransformResult:
        matrix = request.pose.matrix()
        if request.inverse:
            matrix = np.linalg.inv(matrix)
        return TransformResult(
            clouds=[transform_cloud(c, matrix, request.frame) for c in request.clouds]
        )
