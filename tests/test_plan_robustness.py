"""Which of the best grasps a run executes: the one that holds wherever the palm lands."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from shapegrasp.services.planner.robustness import (
    ANGLE_SIGMA,
    POSITION_SIGMA,
    held_share,
    most_robust,
    perturbed,
)


def test_perturbed_palms_scatter_by_millimetres_and_degrees_and_repeat_for_a_seed():
    palm = np.eye(4)
    palm[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    palm[:3, 3] = [0.05, -0.02, 0.12]
    poses = perturbed(palm, 400, seed=3)
    assert poses.shape == (400, 4, 4)
    assert np.array_equal(poses, perturbed(palm, 400, seed=3))
    assert not np.array_equal(poses, perturbed(palm, 400, seed=4))
    offsets = poses[:, :3, 3] - palm[:3, 3]
    assert np.allclose(offsets.std(axis=0), POSITION_SIGMA, rtol=0.2)
    turns = Rotation.from_matrix(poses[:, :3, :3] @ palm[:3, :3].T).as_rotvec()
    assert np.allclose(turns.std(axis=0), ANGLE_SIGMA, rtol=0.2)
    assert np.allclose(np.linalg.det(poses[:, :3, :3]), 1.0)


def test_the_share_that_held_counts_every_trial_that_scored():
    assert held_share([0.0, 12.5, 300.0, 0.0]) == 0.5
    assert held_share([]) == 0.0


def test_the_most_robust_grasp_wins_and_the_better_ranked_of_equals():
    assert most_robust([0.5, 1.0, 0.83]) == 1
    assert most_robust([0.67, 0.33, 0.67]) == 0
    assert most_robust([0.0, 0.0]) == 0
