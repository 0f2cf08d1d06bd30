"""Which grasps a touch prefers: those aimed at the part of the shape nothing observed."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import Pose
from shapegrasp.services.orchestrator.probing import probe_values, uncertainty


def approach_towards(direction: np.ndarray, aim: np.ndarray, distance: float) -> Pose:
    """A palm `distance` back from `aim`, its z axis along `direction`."""
    turn, _ = Rotation.align_vectors([direction], [[0.0, 0.0, 1.0]])
    return Pose.from_matrix(
        np.block([[turn.as_matrix(), (aim - distance * direction)[:, None]], [0, 0, 0, 1]])
    )


def test_a_grasp_aimed_at_the_unseen_back_of_a_box_probes_more_than_one_at_its_seen_front():
    box = trimesh.creation.box((0.06, 0.06, 0.10))
    box.apply_translation((0.0, 0.0, 0.05))
    seen, _ = trimesh.sample.sample_surface_even(box, 4000, seed=1)
    seen = seen[seen[:, 0] < -0.029]  # only the face at x = -0.03 was seen
    front = approach_towards(np.array([1.0, 0.0, 0.0]), np.array([-0.03, 0.0, 0.05]), 0.05)
    back = approach_towards(np.array([-1.0, 0.0, 0.0]), np.array([0.03, 0.0, 0.05]), 0.05)
    side = approach_towards(np.array([0.0, 1.0, 0.0]), np.array([0.0, -0.03, 0.05]), 0.05)
    away = approach_towards(np.array([1.0, 0.0, 0.0]), np.array([0.5, 0.5, 0.05]), 0.05)
    front_value, back_value, side_value, away_value = probe_values(
        box, seen, [front, back, side, away], [0.05] * 4
    )
    assert front_value < 0.4 < 0.9 < back_value <= 1.0
    assert front_value < side_value < back_value
    assert away_value == 0.0  # it reaches no part of the shape


def test_uncertainty_is_zero_where_observed_and_one_far_from_every_observation():
    observed = np.zeros((1, 3))
    values = uncertainty(np.array([[0.0, 0.0, 0.0], [0.015, 0.0, 0.0], [0.2, 0, 0]]), observed)
    assert np.allclose(values, [0.0, 0.5, 1.0])
    assert np.allclose(uncertainty(np.zeros((2, 3)), np.zeros((0, 3))), 1.0)
