"""The evaluation metrics on shapes whose answers are known in closed form."""

import numpy as np
import pytest
import trimesh

from shapegrasp.evaluation.metrics import shape_metrics
from shapegrasp.platform.errors import InvalidRequest

SAMPLES = 40_000
"""dense enough that the sampling adds well under 1 mm to the distances"""


def sphere(radius: float) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=6, radius=radius)


def test_concentric_spheres_5_mm_apart():
    metrics = shape_metrics(sphere(0.050), sphere(0.055), samples=SAMPLES)
    assert metrics.chamfer_mm == pytest.approx(10.0, abs=0.6)  # 5 mm each way, summed
    assert metrics.hausdorff_mm == pytest.approx(5.0, abs=0.6)
    assert metrics.jaccard == pytest.approx((50 / 55) ** 3, abs=0.03)
    assert metrics.precision == metrics.recall == metrics.f1 == 1.0  # all within 10 mm


def test_concentric_spheres_15_mm_apart_share_no_point_within_10_mm():
    metrics = shape_metrics(sphere(0.050), sphere(0.065), samples=SAMPLES)
    assert metrics.chamfer_mm == pytest.approx(30.0, abs=0.6)
    assert metrics.hausdorff_mm == pytest.approx(15.0, abs=0.6)
    assert metrics.jaccard == pytest.approx((50 / 65) ** 3, abs=0.03)
    assert metrics.f1 == 0.0


def test_cube_against_itself_shifted_by_20_mm():
    """A 10 cm cube against the same cube 20 mm along x.

    From a point of one cube to the other: 20 mm from the trailing face; min(20 mm, u, v)
    from the leading face (u, v its distances to the face's edges, uniform on [0, 50 mm]);
    0 on the side faces but for the 20 mm strip that sticks out (mean 10 mm there). Each
    directed mean is (20 + 13.07 + 4 · 0.2 · 10) / 6 = 6.84 mm; a point is within 10 mm of
    the other cube on 66 % of the surface; the solids overlap on 8 of 12 cm.
    """
    cube = trimesh.creation.box((0.1, 0.1, 0.1))
    shifted = cube.copy().apply_translation([0.02, 0.0, 0.0])
    metrics = shape_metrics(shifted, cube, samples=SAMPLES)
    leading_face_mean = 50 / 3 * (1 - 0.6**3)
    directed = (20 + leading_face_mean + 4 * 0.2 * 10) / 6
    # where the surfaces coincide, the nearest sample is half a sample spacing (0.6 mm) away
    assert metrics.chamfer_mm == pytest.approx(2 * directed, abs=1.0)
    assert metrics.hausdorff_mm == pytest.approx(20.0, abs=0.6)
    assert metrics.jaccard == pytest.approx(8 / 12, abs=0.02)
    within = 1 - (1 + 0.64 + 4 * 0.1) / 6
    assert metrics.precision == pytest.approx(within, abs=0.02)
    assert metrics.recall == pytest.approx(within, abs=0.02)
    assert metrics.f1 == pytest.approx(within, abs=0.02)


def test_the_same_shape_scores_perfectly_up_to_sampling():
    metrics = shape_metrics(sphere(0.05), sphere(0.05), samples=SAMPLES)
    assert metrics.chamfer_mm < 1.0 and metrics.jaccard > 0.99 and metrics.f1 == 1.0


def test_a_mesh_with_holes_is_refused_for_jaccard():
    torn = sphere(0.05)
    torn.update_faces(np.arange(len(torn.faces)) > 5)
    with pytest.raises(InvalidRequest, match="not watertight"):
        shape_metrics(torn, sphere(0.05))
