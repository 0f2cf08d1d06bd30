"""Shape metrics against ground truth, as the paper reports them (lengths in millimetres).

- Chamfer distance: the sum of the two directed mean nearest-neighbour distances.
- Hausdorff distance: the larger of the two directed maximum distances.
- Jaccard similarity: intersection over union of the two solids on a voxel grid.
- Precision / recall / F1 at radius r: a point is a true positive within r of the other set
  (as in NVIDIA Kaolin).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from shapegrasp.geometry.raycast import occupied, raycasting_scene
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import ShapeMetrics

SAMPLES = 10_000
VOXEL_PITCH = 0.005
F1_RADIUS = 0.010


def surface_points(mesh: trimesh.Trimesh, count: int = SAMPLES, seed: int = 0) -> np.ndarray:
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return points


def directed_distances(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(nearest distance of each point of a to b, of each point of b to a)."""
    return cKDTree(b).query(a)[0], cKDTree(a).query(b)[0]


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    ab, ba = directed_distances(a, b)
    return float(ab.mean() + ba.mean())


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    ab, ba = directed_distances(a, b)
    return float(max(ab.max(), ba.max()))


def precision_recall_f1(
    pred: np.ndarray,
    truth: np.ndarray,
    radius: float = F1_RADIUS,
) -> tuple[float, float, float]:
    to_truth, to_pred = directed_distances(pred, truth)
    precision, recall = float(np.mean(to_truth <= radius)), float(np.mean(to_pred <= radius))
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return precision, recall, f1


def jaccard(pred: trimesh.Trimesh, truth: trimesh.Trimesh, pitch: float = VOXEL_PITCH) -> float:
    """Voxel IoU of two watertight solids (voxel centres on one grid over both)."""
    for name, mesh in (("predicted", pred), ("true", truth)):
        if not mesh.is_watertight:
            raise InvalidRequest(f"the {name} mesh is not watertight: Jaccard needs solids")
    low = np.minimum(pred.bounds[0], truth.bounds[0])
    high = np.maximum(pred.bounds[1], truth.bounds[1])
    axes = [np.arange(low[i] + pitch / 2, high[i], pitch) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    a = occupied(raycasting_scene(pred), centres)
    b = occupied(raycasting_scene(truth), centres)
    union = np.sum(a | b)
    return float(np.sum(a & b) / union) if union else 0.0


def shape_metrics(
    pred: trimesh.Trimesh,
    truth: trimesh.Trimesh,
    samples: int = SAMPLES,
    pitch: float = VOXEL_PITCH,
    radius: float = F1_RADIUS,
    seed: int = 0,
) -> ShapeMetrics:
    """Every metric of the design for a predicted mesh against the true one."""
    a, b = surface_points(pred, samples, seed), surface_points(truth, samples, seed + 1)
    precision, recall, f1 = precision_recall_f1(a, b, radius)
    return ShapeMetrics(
        chamfer_mm=chamfer(a, b) * 1000,
        hausdorff_mm=hausdorff(a, b) * 1000,
        jaccard=jaccard(pred, truth, pitch),
        precision=precision,
        recall=recall,
        f1=f1,
    )
