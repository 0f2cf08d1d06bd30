"""Procedural household shapes as signed distance functions, for training and testing.

Every shape stands upright in its own frame: bounding box centred on the z axis, lowest point
on z = 0, metres, realistic sizes (4–30 cm). Distances are negative inside. Unions take the
minimum, which is exact outside and a lower bound inside — enough for IGR-style training.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

SDF = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Shape:
    name: str
    sdf: SDF
    half_extent: float
    """Half the largest side of the bounding box, m."""


def _polygon_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance from 2-D `points` to a closed polygon (negative inside)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    edge = b - a
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * edge).sum(-1) / np.maximum((edge * edge).sum(-1), 1e-12), 0.0, 1.0)
    distance = np.linalg.norm(rel - t[..., None] * edge, axis=-1).min(axis=1)
    y = points[:, 1:2]
    crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    x_at = a[None, :, 0] + (y - a[None, :, 1]) * edge[None, :, 0] / np.where(
        edge[None, :, 1] == 0, 1e-12, edge[None, :, 1]
    )
    inside = (crosses & (points[:, 0:1] < x_at)).sum(axis=1) % 2 == 1
    return np.where(inside, -distance, distance)


def revolved(profile: np.ndarray) -> SDF:
    """The solid of revolution of a closed (radius, height) polygon about the z axis."""

    def sdf(p: np.ndarray) -> np.ndarray:
        rho = np.linalg.norm(p[:, :2], axis=1)
        return _polygon_distance(np.column_stack([rho, p[:, 2]]), profile)

    return sdf


def box(size: np.ndarray, rounding: float = 0.0) -> SDF:
    half = np.asarray(size) / 2 - rounding
    centre = np.array([0.0, 0.0, size[2] / 2])

    def sdf(p: np.ndarray) -> np.ndarray:
        q = np.abs(p - centre) - half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0) - rounding

    return sdf


def ellipsoid(radii: np.ndarray) -> SDF:
    centre = np.array([0.0, 0.0, radii[2]])

    def sdf(p: np.ndarray) -> np.ndarray:
        k0 = np.linalg.norm((p - centre) / radii, axis=1)
        k1 = np.linalg.norm((p - centre) / radii**2, axis=1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-9)

    return sdf


def capsule(a: np.ndarray, b: np.ndarray, radius: float) -> SDF:
    def sdf(p: np.ndarray) -> np.ndarray:
        ab = b - a
        t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
        return np.linalg.norm(p - a - t[:, None] * ab, axis=1) - radius

    return sdf


def handle(centre_x: float, centre_z: float, radius: float, thickness: float) -> SDF:
    """Half a torus in the x–z plane, bulging to +x: a mug's or pitcher's handle."""

    def sdf(p: np.ndarray) -> np.ndarray:
        x, y, z = p[:, 0] - centre_x, p[:, 1], p[:, 2] - centre_z
        arc = np.where(  # distance to the half circle in the x–z plane: the arc or its ends
            x >= 0.0,
            np.abs(np.sqrt(x**2 + z**2) - radius),
            np.sqrt(x**2 + (np.abs(z) - radius) ** 2),
        )
        return np.sqrt(arc**2 + y**2) - thickness

    return sdf


def union(*parts: SDF) -> SDF:
    return lambda p: np.min([part(p) for part in parts], axis=0)


def _cup_profile(radius: float, height: float, wall: float, taper: float) -> np.ndarray:
    top = radius * (1 + taper)
    return np.array(
        [
            [0.0, 0.0],
            [radius, 0.0],
            [top, height],
            [top - wall, height],
            [radius - wall, wall],
            [0.0, wall],
        ]
    )


def _bottle_profile(rng: np.random.Generator, radius: float, height: float) -> np.ndarray:
    neck = radius * rng.uniform(0.25, 0.5)
    shoulder = height * rng.uniform(0.55, 0.8)
    neck_start = shoulder + (height - shoulder) * rng.uniform(0.3, 0.6)
    return np.array(
        [
            [0.0, 0.0],
            [radius * 0.95, 0.0],
            [radius, 0.01],
            [radius, shoulder],
            [neck, neck_start],
            [neck, height],
            [0.0, height],
        ]
    )


def random_shape(rng: np.random.Generator, index: int = 0) -> Shape:
    """One household shape drawn at random: boxes, cans, bottles, cups, mugs, pitchers,
    bowls, ellipsoids, lying capsules, tools, cones."""
    kind = rng.choice(
        [
            "box",
            "can",
            "bottle",
            "cup",
            "mug",
            "pitcher",
            "bowl",
            "ellipsoid",
            "capsule",
            "tool",
            "cone",
        ]
    )
    u = rng.uniform
    if kind == "box":
        size = np.array([u(0.04, 0.20), u(0.04, 0.20), u(0.03, 0.28)])
        sdf, extent = box(size, u(0.0, 0.008)), size.max() / 2
    elif kind == "can":
        r, h = u(0.025, 0.07), u(0.05, 0.25)
        sdf, extent = revolved(np.array([[0, 0], [r, 0], [r, h], [0, h]])), max(r, h / 2)
    elif kind == "bottle":
        r, h = u(0.025, 0.06), u(0.12, 0.30)
        sdf, extent = revolved(_bottle_profile(rng, r, h)), h / 2
    elif kind in ("cup", "mug", "pitcher"):
        r, h = u(0.03, 0.06), u(0.06, 0.14) if kind != "pitcher" else u(0.14, 0.24)
        taper = u(-0.1, 0.25)
        body = revolved(_cup_profile(r, h, u(0.004, 0.01), taper))
        if kind == "cup":
            sdf = body
        else:
            grip = handle(r * (1 + taper / 2), h * 0.55, h * u(0.2, 0.3), u(0.005, 0.009))
            sdf = union(body, grip)
        extent = max(r * (1 + abs(taper)) + h * 0.3, h / 2)
    elif kind == "bowl":
        r, h = u(0.05, 0.12), u(0.04, 0.08)
        sdf, extent = revolved(_cup_profile(r * 0.5, h, u(0.004, 0.008), 1.0)), r
    elif kind == "ellipsoid":
        radii = np.array([u(0.02, 0.10), u(0.02, 0.10), u(0.02, 0.08)])
        sdf, extent = ellipsoid(radii), radii.max()
    elif kind == "capsule":
        length, r = u(0.06, 0.22), u(0.012, 0.04)
        a, b = np.array([-length / 2, 0, r]), np.array([length / 2, u(-0.03, 0.03), r])
        sdf, extent = capsule(a, b, r), length / 2 + r
    elif kind == "tool":
        length, r = u(0.10, 0.22), u(0.01, 0.02)
        head = np.array([u(0.03, 0.08), u(0.02, 0.05), u(0.03, 0.08)])
        shaft = capsule(np.array([-length / 2, 0, r]), np.array([length / 2, 0, r]), r)
        top = box(head)
        sdf = union(shaft, lambda p: top(p - [length / 2, 0, 0]))
        extent = length / 2 + head[0] / 2
    else:  # cone
        r, h = u(0.03, 0.08), u(0.05, 0.20)
        sdf, extent = revolved(np.array([[0, 0], [r, 0], [r * u(0.1, 0.6), h], [0, h]])), h / 2
    return Shape(f"{kind}-{index:04d}", _upright(sdf, extent), float(extent) + 0.02)


def _upright(sdf: SDF, extent: float) -> SDF:
    """The same solid shifted so its bounding box is centred on z and rests on z = 0."""
    grid = np.linspace(-extent - 0.03, extent + 0.03, 48)
    lattice = np.stack(np.meshgrid(grid, grid, grid + extent, indexing="ij"), -1).reshape(-1, 3)
    inside = lattice[sdf(lattice) < 0]
    if len(inside) == 0:
        return sdf
    low, high = inside.min(axis=0), inside.max(axis=0)
    shift = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    return lambda p: sdf(p + shift)
