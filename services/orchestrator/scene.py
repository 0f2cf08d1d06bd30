"""Several objects on the table: which is which from one view to the next, and what each
one's neighbours are.

Perception numbers the objects of a view nearest the workspace's centre first; the `Table`
gives them ids at the first view and keeps each id on the same object at every later view,
by where the objects stand (the target, grasped and perhaps pushed, keeps its id when it is
the one that moved). Objects set down in the drop zone are no longer on the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from shapegrasp.schemas import (
    CameraView,
    ObjectRecord,
    Obstacle,
    PointCloud,
    SegmentedObject,
    SegmentResult,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.evidence import merged

MATCH_DISTANCE = 0.06
"""m: an object of a new view whose centre lies this close to a known object's is that one"""
PUSHED_DISTANCE = 0.20
"""m: a known object not found within `MATCH_DISTANCE` is the nearest unmatched object of the
new view within this (it was pushed, or knocked over)"""
DROP_RADIUS = 0.10
"""m about the drop zone (x, y): what stands there was set aside, not left to clear"""
MOVED = 0.01
"""m: a neighbour whose centre moved farther than this since its completion is completed anew"""


@dataclass
class OnTable:
    """One object on the table, as the last view that found it saw it (world frame)."""

    object_id: int
    seen: SegmentedObject
    camera: CameraView
    mesh: TriangleMesh | None = None
    """its completion from `completed_from`'s view, world frame"""
    completed_from: np.ndarray | None = None
    """its centre at the view it was completed from"""

    @property
    def centre(self) -> np.ndarray:
        return self.seen.cloud.points.mean(axis=0)

    @property
    def stale(self) -> bool:
        """Whether it has no completion, or moved since its completion."""
        if self.mesh is None or self.completed_from is None:
            return True
        return bool(np.linalg.norm(self.centre - self.completed_from) > MOVED)

    def record(self) -> ObjectRecord:
        centre = tuple(float(c) for c in self.centre)
        return ObjectRecord(
            object_id=self.object_id, centre=centre, points=len(self.seen.cloud.points)
        )


class Table:
    """The objects on the table by id, kept from one view to the next."""

    def __init__(
        self, drop_zone: tuple[float, float], known: list[ObjectRecord] | None = None
    ) -> None:
        """`known`: the objects a run recorded before it stopped, which a resumed run's first
        view finds again where they stood."""
        self.drop_zone = np.array(drop_zone)
        self.objects: dict[int, OnTable] = {}
        self._remembered = {o.object_id: np.array(o.centre) for o in known or []}
        """where each recorded object stood, until the first view"""
        self._next_id = max(self._remembered, default=0) + 1

    def look(
        self,
        found: SegmentResult,
        camera: CameraView,
        target: int | None = None,
        whole: bool = True,
    ) -> None:
        """Take a new view's objects (`SegmentResult.objects`, in perception's order): each
        keeps the id of the known object it stands where (within `MATCH_DISTANCE`, paired one
        to one by distance); the known objects left over are paired with the objects left
        over within `PUSHED_DISTANCE` (they were pushed or knocked over), and the `target`,
        when still unpaired, with the nearest left over at any distance.

        A `whole` view (the table camera's between turns, the survey's) gives the rest new
        ids, and known objects it does not see have left the table. A view during a turn
        may hold part of the table only (the camera turned to the target, the hand in view):
        the known objects it misses stay as last seen, and it adds none."""
        fresh = [o for o in found.objects if not self._set_aside(o)]
        centres = np.array([o.cloud.points.mean(axis=0) for o in fresh]).reshape(-1, 3)
        known = {i: o.centre for i, o in self.objects.items()} or self._remembered
        self._remembered = {}
        ids = list(known)
        pairs: dict[int, int] = {}
        if ids and len(fresh):
            cost = np.linalg.norm(
                np.array([known[i] for i in ids])[:, None, :2] - centres[None, :, :2], axis=2
            )
            for row, col in zip(*linear_sum_assignment(cost), strict=True):
                if cost[row, col] <= MATCH_DISTANCE:
                    pairs[col] = ids[row]
            rows = [k for k, i in enumerate(ids) if i not in pairs.values()]
            cols = [j for j in range(len(fresh)) if j not in pairs]
            if rows and cols:  # what moved farther: paired by distance, up to PUSHED_DISTANCE
                rest = cost[np.ix_(rows, cols)]
                for row, col in zip(*linear_sum_assignment(rest), strict=True):
                    if rest[row, col] <= PUSHED_DISTANCE:
                        pairs[cols[col]] = ids[rows[row]]
        if target in known and target not in pairs.values():
            unmatched = [j for j in range(len(fresh)) if j not in pairs]
            if unmatched:
                last = known[target]
                pairs[min(unmatched, key=lambda j: np.linalg.norm(centres[j] - last))] = target
        now = {} if whole else {i: o for i, o in self.objects.items() if i not in pairs.values()}
        for j, seen in enumerate(fresh):
            object_id = pairs.get(j)
            if object_id is None:
                if not whole:
                    continue
                object_id, self._next_id = self._next_id, self._next_id + 1
                now[object_id] = OnTable(object_id, seen, camera)
            elif object_id in self.objects:
                before = self.objects[object_id]
                now[object_id] = OnTable(
                    object_id, seen, camera, before.mesh, before.completed_from
                )
            else:
                now[object_id] = OnTable(object_id, seen, camera)
        self.objects = dict(sorted(now.items()))

    def _set_aside(self, seen: SegmentedObject) -> bool:
        centre = seen.cloud.points.mean(axis=0)[:2]
        return bool(np.linalg.norm(centre - self.drop_zone) < DROP_RADIUS)

    def nearest(self, found: SegmentResult, object_id: int) -> PointCloud | None:
        """The object of another view (`SegmentResult.objects`) whose centre lies nearest (x, y)
        where `object_id` was last seen; None when that view found none, or the object is not
        on the table."""
        known = self.objects.get(object_id)
        if not found.objects or known is None:
            return None
        last = known.centre[:2]
        return min(
            (o.cloud for o in found.objects),
            key=lambda cloud: float(np.linalg.norm(cloud.points.mean(axis=0)[:2] - last)),
        )

    def neighbours(self, object_id: int) -> list[OnTable]:
        return [o for i, o in self.objects.items() if i != object_id]

    def neighbour_points(self, object_id: int) -> PointCloud | None:
        """What the last view saw of every object but `object_id`, world frame."""
        others = [o.seen.cloud for o in self.neighbours(object_id)]
        return merged(others, "world") if others else None

    def obstacles(self, object_id: int) -> list[Obstacle]:
        """The completed shapes of every object but `object_id`, world frame."""
        return [
            Obstacle(name=f"object {o.object_id}", mesh=o.mesh)
            for o in self.neighbours(object_id)
            if o.mesh is not None
        ]
