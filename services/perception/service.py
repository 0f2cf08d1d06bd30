"""Wiring of the perception service.

It answers `keys.PERCEPTION_SEGMENT`, `PERCEPTION_TRACK` and `PERCEPTION_TRANSFORM`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import cast

import numpy as np
from pydantic import Field

from shapegrasp.platform import keys
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.platform.settings import ServiceSettings
from shapegrasp.schemas import (
    PointCloud,
    Pose,
    SegmentedObject,
    SegmentRequest,
    SegmentResult,
    Timing,
    TrackRequest,
    TrackResult,
    TransformRequest,
    TransformResult,
)
from shapegrasp.schemas.geometry import transformed
from shapegrasp.services.perception.segment import SegmentConfig, segment, segment_all
from shapegrasp.services.perception.tracking import (
    SHAPE_FIT,
    TrackConfig,
    seen_through,
    track,
    track_shape,
)
from shapegrasp.services.perception.transforms import transform_cloud


class PerceptionSettings(ServiceSettings):
    segmentation: SegmentConfig = Field(
        default_factory=SegmentConfig,
        description="table plane, clusters, normals (a request's workspace and point count win)",
    )
    tracking: TrackConfig = Field(default_factory=TrackConfig, description="ICP and its judge")
    held_min_fitness: float = Field(
        0.3,
        gt=0.0,
        le=1.0,
        description="the judge's least fitness with the hand closed on the object, which hides "
        "part of it",
    )
    shape_min_fitness: float = Field(
        SHAPE_FIT.min_fitness,
        gt=0.0,
        le=1.0,
        description="the share of a view that a completed shape must explain to place it",
    )


class PerceptionService(Service):
    name = "perception"
    settings_model = PerceptionSettings

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.settings = cast(PerceptionSettings, context.settings)
        tracking = self.settings.tracking
        self.held = dataclasses.replace(tracking, min_fitness=self.settings.held_min_fitness)
        self.shape_fit = dataclasses.replace(tracking, min_fitness=self.settings.shape_min_fitness)

    def operations(self) -> dict[keys.Operation, Handler]:
        return {
            keys.PERCEPTION_SEGMENT: self.segment,
            keys.PERCEPTION_TRACK: self.track,
            keys.PERCEPTION_TRANSFORM: self.transform,
        }

    def segment(self, request: SegmentRequest) -> SegmentResult:
        start = time.perf_counter()
        config = dataclasses.replace(
            self.settings.segmentation,
            workspace=request.workspace,
            target_points=request.target_points,
        )
        if request.all_objects:
            every = segment_all(request.frame, config)
            found = every[0] if every else None
        else:
            every, found = [], segment(request.frame, config)
        done = time.perf_counter()
        none = PointCloud(points=np.zeros((0, 3)))
        return SegmentResult(
            cloud=none if found is None else PointCloud(points=found.points, normals=found.normals),
            table_plane=None if found is None or found.plane is None else tuple(found.plane),
            object_pixels=0 if found is None else int(found.mask.sum()),
            reaches_image_border=found is not None and found.reaches_border,
            objects=[
                SegmentedObject(
                    cloud=PointCloud(points=f.points, normals=f.normals),
                    object_pixels=int(f.mask.sum()),
                    reaches_image_border=f.reaches_border,
                )
                for f in every
            ],
            timing=Timing(total_s=done - start, segment_s=done - start),
        )

    def track(self, request: TrackRequest) -> TrackResult:
        start = time.perf_counter()
        exclude = None if request.exclude is None else request.exclude.points
        initial = None if request.initial is None else request.initial.matrix()
        expected = None if initial is None else transformed(request.canonical.points, initial)
        config = dataclasses.replace(self.settings.segmentation, workspace=request.workspace)
        found = segment(request.frame, config, exclude, request.exclude_radius_m, expected)
        segmented = time.perf_counter()
        if request.shape:
            result = track_shape(
                request.canonical.points, found.points, request.frame, self.shape_fit, initial
            )
        else:
            result = track(
                request.canonical.points,
                found.points,
                self.held if exclude is not None else self.settings.tracking,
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
