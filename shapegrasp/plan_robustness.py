"""How robust a planned grasp is: the share of its trials that hold when the palm is placed
a little off, as a real robot places it (calibration, tracking and the completed shape are
each off by millimetres and degrees), and when the shape's unseen surface lies a little
farther out or in than the completion put it.

One trial of a candidate is a single sample of chaotic contact physics: a grasp that held
once may have pushed the object along on the approach and held by luck. Re-simulating the
best grasps from perturbed palm poses tells a grasp that holds wherever it lands from one
that holds only where it was tried, and the run executes the first kind::

    poses = perturbed(palm, trials=6, seed=7)       # 6 × 4×4, palm frame jittered
    share = held_share(qualities)                   # of the trials' q, the share > 0
    grown, shrunk = unseen_offsets(mesh, evidence, margin=0.005)
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from shapegrasp.raycast import raycasting_scene, signed_distance
from shapegrasp.surface import extract

POSITION_SIGMA = 0.003
"""m, per axis: how far off a robot's palm lands from the planned pose"""
ANGLE_SIGMA = np.radians(3.0)
"""rad, per axis of the rotation vector"""
SEEN_RADIUS = 0.004
"""m: the surface this close to evidence (a seen or touched point) is where it was observed"""
BLEND = 0.01
"""m: beyond `SEEN_RADIUS`, the offset of the unseen surface grows to its full margin over
this distance, so the hypotheses join the observed surface without a step"""
GRID = 0.0025
"""m: the voxel of the level sets the hypotheses are meshed from"""


def perturbed(palm: np.ndarray, trials: int, seed: int) -> np.ndarray:
    """`trials` palm poses (N×4×4, world) near `palm`: moved by Gaussian offsets and turned
    about the palm's own origin; the same for the same seed."""
    rng = np.random.default_rng(seed)
    out = np.tile(palm, (trials, 1, 1))
    out[:, :3, 3] += rng.normal(0.0, POSITION_SIGMA, (trials, 3))
    turns = Rotation.from_rotvec(rng.normal(0.0, ANGLE_SIGMA, (trials, 3))).as_matrix()
    out[:, :3, :3] = turns @ palm[:3, :3]
    return out


def trial_seed(plan_seed: int, index: int) -> int:
    """The seed of the perturbed trials of the `index`-th grasp checked from a plan."""
    return plan_seed * 7919 + index


def held_share(qualities: list[float]) -> float:
    """The share of trials that held the object (q > 0: every trial that drops it scores 0)."""
    return float(np.mean(np.asarray(qualities) > 0.0)) if qualities else 0.0


def most_robust(shares: list[float]) -> int:
    """The index of the grasp to execute: the highest share, the better-ranked of equals."""
    return max(range(len(shares)), key=lambda i: (shares[i], -i))


def unseen_offsets(
    mesh: trimesh.Trimesh, evidence: np.ndarray, margin: float
) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Two hypotheses of the shape (world frame, the table at z = 0): `mesh` with the surface
    that no `evidence` point (N×3) is near grown out by `margin`, and shrunk in by it.

    The completion is exact where the object was seen or touched and a guess elsewhere: on
    the household validation split its unseen surface lies a median 0.8 mm out, and a
    quarter of it more than 12 mm out (round objects completed short at the back, bowls
    bloated). A grasp that holds on both hypotheses does not hang on that guess. Each is the
    zero level of `mesh`'s signed distance offset by the margin times how unseen a point is,
    kept above the table the object stands on; a part thinner than twice the margin that
    nothing saw may vanish from the shrunk one."""
    scene, evidence_tree = raycasting_scene(mesh), cKDTree(evidence)

    def offset_by(sign: float):
        def field(points: np.ndarray) -> np.ndarray:
            near, _ = evidence_tree.query(points, distance_upper_bound=SEEN_RADIUS + BLEND)
            unseen = np.clip((near - SEEN_RADIUS) / BLEND, 0.0, 1.0)  # none near: inf → 1
            offset = signed_distance(scene, points) - sign * margin * unseen
            return np.maximum(offset, -points[:, 2])

        return field

    pad = margin + 2 * GRID
    low, high = mesh.bounds[0] - pad, mesh.bounds[1] + pad
    low[2] = (np.floor(low[2] / GRID) + 0.5) * GRID  # the table plane between two layers
    grown, shrunk = (extract(offset_by(sign), low, high, GRID) for sign in (1.0, -1.0))
    return grown, shrunk
