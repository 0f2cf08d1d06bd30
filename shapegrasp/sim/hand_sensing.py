"""What a simulated hand senses and where its body is: contacts with a body, distances to it,
the fingers' joint positions, tactile pads, points on its surfaces (the free space it
occupies) and the hulls of its links (its extreme points)."""

from __future__ import annotations

import functools

import numpy as np
import trimesh
from pybullet_utils.bullet_client import BulletClient

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import GripperSpec, TactileReading
from shapegrasp.schemas.geometry import transformed
from shapegrasp.sim import tactile
from shapegrasp.sim.body import collision_mesh, link_frames


class HandSensing:
    """The senses of one hand body: `links` maps its link names to indices, `fingers` lists
    the joints of `spec.fingers`."""

    def __init__(
        self,
        client: BulletClient,
        body: int,
        links: dict[str, int],
        fingers: list[int],
        spec: GripperSpec,
    ) -> None:
        self.client, self.body, self.links, self.spec = client, body, links, spec
        self.fingers = fingers
        surfaces = {link: collision_mesh(client, body, link) for link in links.values()}
        self.surfaces = {link: mesh for link, mesh in surfaces.items() if mesh is not None}
        named = {name for pad in spec.tactile for name in (pad.link, *pad.force_links)}
        if unknown := sorted(named - set(links)):
            raise InvalidRequest(
                f"gripper {spec.name!r}: its tactile pads name links its URDF lacks: {unknown}"
            )
        self.pads = [
            tactile.lay_out(
                client, body, links[pad.link], pad, tuple(links[name] for name in pad.force_links)
            )
            for pad in spec.tactile
        ]

    def touches(self, body: int) -> bool:
        return len(self.client.getContactPoints(self.body, body)) > 0

    def collides(self, body: int, margin: float = 0.0) -> bool:
        """Whether any part of the hand is within `margin` of `body`, without stepping."""
        return len(self.client.getClosestPoints(self.body, body, margin)) > 0

    def clearance(self, body: int, horizon: float) -> float:
        """The hand's distance to `body`, m (`horizon` when farther than that), without
        stepping."""
        found = self.client.getClosestPoints(self.body, body, horizon)
        return min((c[8] for c in found), default=horizon)

    def contact_links(self, body: int) -> list[str]:
        names = {index: name for name, index in self.links.items()}
        return sorted({names[c[3]] for c in self.client.getContactPoints(self.body, body)})

    def finger_positions(self) -> list[float]:
        return [s[0] for s in self.client.getJointStates(self.body, self.fingers)]

    def tactile(self, target: int, surface: trimesh.Trimesh | None = None) -> TactileReading:
        """What the pads feel of `target`; on `surface`, its true mesh in the world, if given."""
        return tactile.read(self.client, self.body, target, self.pads, surface)

    def pad_centre(self) -> np.ndarray | None:
        """The middle of the box around every tactile element's centre as the hand stands now,
        in the world frame: where the hand closes on what it grasps (None without pads)."""
        if not self.pads:
            return None
        frames = link_frames(self.client, self.body, sorted({pad.link for pad in self.pads}))
        centres = [transformed(pad.centres, frames[pad.link]) for pad in self.pads]
        centres = np.concatenate(centres)
        return (centres.min(axis=0) + centres.max(axis=0)) / 2

    @functools.cached_property
    def _hulls(self) -> dict[int, np.ndarray]:
        return {link: mesh.convex_hull.vertices for link, mesh in self.surfaces.items()}

    def hull_vertices(self) -> np.ndarray:
        """The vertices of every link's convex hull as the hand stands now, in the world frame:
        the hand's farthest point in any direction is one of them (surface samples miss a
        curved fingertip's lowest point, which the robot's table check finds)."""
        links = sorted(self._hulls)
        frames = link_frames(self.client, self.body, links)
        return np.concatenate([transformed(self._hulls[link], frames[link]) for link in links])

    def lowest(self) -> float:
        """The height of the hand's lowest point as it stands now, m (`hull_vertices`)."""
        return float(self.hull_vertices()[:, 2].min())

    def free_space(self, count: int | None = None, seed: int = 0) -> np.ndarray:
        """Points on the surfaces of every link as the hand stands now, in the world frame."""
        count = self.spec.free_space_points if count is None else count
        links = sorted(self.surfaces)
        areas = np.array([self.surfaces[link].area for link in links])
        shares = np.random.default_rng(seed).multinomial(count, areas / areas.sum())
        frames = link_frames(self.client, self.body, links)
        clouds = []
        for link, share in zip(links, shares, strict=True):
            if share:
                local, _ = trimesh.sample.sample_surface(self.surfaces[link], int(share), seed=seed)
                clouds.append(transformed(local, frames[link]))
        return np.concatenate(clouds) if clouds else np.zeros((0, 3))
